"""Events of a walk along an equilibrium branch, in the style of the continuation libraries.

An event is a scalar function g on the points of a walk (`Event.value`); it occurs between two
successive points a, b where g changes sign (in the event's `direction`: +1 rising, -1
falling, 0 either; `detect`), and `locate` finds it between them with the bracketing root
finder (casmem.solvers.core.roots.bracket) on warm-started solves. A `terminal` event ends the
walk (with the Stop reason `stop`).

Every event class is registered in EVENTS by name (`@register`) and built per walk from the
walk itself (`cls(walk)`), when `cls.applies(walk)`. The drivers act on the built-in ones (a fold
is recorded, the neck stop lands the walk on its threshold, a jump is traced or bracketed, a
switch of control re-solves the last point); any other registered event is handled by the
driver's generic rule (casmem.solvers.driver.Driver.check_events): located between the two
points, logged in run.json's events, and if terminal the walk stops after the point. Adding an
event (e.g. an error-tolerance breach: g = tolerance - error estimate, falling) is one class and
one registration.
"""
from __future__ import annotations

import math
from typing import ClassVar, Optional

import numpy as np

from .held import FREE, HeldEquilibrium, TracePoint, free_point
from .roots import Probe, Root, RootStatus, bracket, extremum, failed, vertex
from ..outcomes import StopReason, TracedFold
from ...transcription.solution import Solution

EVENTS: dict = {}
NECK_TOL_NM = 1e-4      # the neck stop is landed on to this (nm)


def register(cls):
    """Register an event class under its name (the one registration a new event needs)."""
    EVENTS[cls.name] = cls
    return cls


def watched(walk) -> dict:
    """name -> event of every registered class that applies to this walk."""
    return {name: cls(walk) for name, cls in EVENTS.items() if cls.applies(walk)}


def crossed(ga: float, gb: float, direction: int = 0) -> bool:
    """Whether g changes sign from ga to gb (nan: unknown, no crossing)."""
    if not (ga == ga and gb == gb) or (ga >= 0) == (gb >= 0):
        return False
    return direction == 0 or (direction > 0) == (gb >= 0)


class Event:
    """An event of a walk (see the module docstring). `builtin` events are acted on by the
    drivers themselves; the others by the generic rule."""
    name: ClassVar[str] = ""
    direction: ClassVar[int] = 0
    terminal: ClassVar[bool] = False
    stop: ClassVar[Optional[StopReason]] = None
    builtin: ClassVar[bool] = False
    search: ClassVar[dict] = {"method": "illinois", "max_iter": 30}   # bracket's options for `locate`

    def __init__(self, walk):
        self.walk = walk

    @classmethod
    def applies(cls, walk) -> bool:
        return True

    def value(self, point: TracePoint) -> float:
        raise NotImplementedError

    def detect(self, a: TracePoint, b: TracePoint) -> bool:
        return crossed(self.value(a), self.value(b), self.direction)

    def locate(self, evaluate, a: TracePoint, b: TracePoint, x=lambda p: p.value) -> Root:
        """The root of g between a and b; evaluate(x, search) -> Probe of g at x (the walk's
        point there as its data); x(point): the coordinate the search runs in."""
        return bracket(evaluate, Probe(x(a), self.value(a), a), Probe(x(b), self.value(b), b), **self.search)

    def message(self, root: Root) -> str:
        """What run.json's events say of a located event (at the point nearest it)."""
        p = root.data if root.best is not None else None
        where = "?" if p is None else f"{p.value:.8g}"
        state = "" if root.converged else f" (not converged: {root.status.value})"
        return f"{self.name}: at {self.walk.par} = {where}{state}"


def neck(sol: Solution) -> float:
    n = sol.neck_radius()
    return np.inf if n is None else n


@register
class NeckStop(Event):
    """The neck radius falls below scan.stop_when.neck_radius_below: g = neck - threshold
    (dimensionless; +inf without a neck). Landed on from the narrow side to NECK_TOL_NM."""
    name = "neck stop"
    direction = -1
    terminal = True
    stop = StopReason.NECK
    builtin = True

    def __init__(self, walk):
        super().__init__(walk)
        self.threshold_nm = walk.neck_stop
        self.R0 = walk.R0
        self.target = self.threshold_nm / self.R0
        self.tol = NECK_TOL_NM / self.R0

    @classmethod
    def applies(cls, walk) -> bool:
        return walk.neck_stop is not None

    def value(self, point) -> float:
        return neck(point.solution) - self.target

    def past(self, sol: Solution) -> bool:
        """A converged solution whose neck is below the stop."""
        n = sol.neck_radius() if sol.converged else None
        return n is not None and n * self.R0 < self.threshold_nm

    def landing(self, solve_at, advance, v0: float, sol0: Solution, v1: float, sol1: Solution):
        """(value, solution) where the neck crosses the stop between a wide (v0, sol0) and a
        narrow (v1, sol1) point of plain continuation, on the narrow side within NECK_TOL_NM
        (or a bracket of 1e-9 relative): Illinois regula falsi in the parameter. A solve that
        fails (a closing neck is hard: steps there often need halving) is retried in halved
        sub-steps from the wide end (`advance`, which may itself stop on a sub-step past the
        stop: a new narrow end), then from the narrow end; only if all fail does the search
        stop, on the last bracket."""
        def evaluate(v, search):
            s = solve_at(v, search.a.data)
            if not s.converged:
                st = advance(search.a.x, search.a.data, v)
                s, v = st.solution, st.value
            if not s.converged:
                s = solve_at(v, search.b.data)
            return Probe(v, neck(s) - self.target, s) if s.converged else failed(v, s)
        root = bracket(evaluate, Probe(v0, neck(sol0) - self.target, sol0), Probe(v1, neck(sol1) - self.target, sol1),
                       method="illinois", ftol=self.tol, rtol=1e-9, side=-1, margin=1e-3, max_iter=60)
        return root.b.x, root.b.data

    def land_trace(self, last: TracePoint, pt: TracePoint, n_bisect: int = 40) -> TracePoint:
        """pt, or if the neck crossed the stop from last to pt the point where it does (within
        NECK_TOL_NM, on its narrow side), bisected between them: in the parameter on a free
        branch, in the held displacement on a held one."""
        tr = self.walk
        if not self.detect(last, pt):
            return pt
        held_walk = pt.control != FREE
        coord = (lambda p: p.zc) if held_walk else (lambda p: p.value)

        def evaluate(x, search):
            lo, hi = search.a.data, search.b.data
            if not held_walk:
                sol = tr.held.free_between(x, lo, hi)
                if sol is None:
                    return failed(x)
                mid = free_point(x, sol)
            else:
                if lo.control != hi.control:
                    return failed(x)
                eq = tr.held.equilibrium(x, 0.5 * (lo.value + hi.value), lo.solution, lo.dF_dv, tr.control)
                if eq is None:
                    return failed(x)
                mid = tr.held.point(eq, x, tr.control)
            return Probe(x, self.value(mid), mid)
        root = bracket(evaluate, Probe(coord(last), self.value(last), last), Probe(coord(pt), self.value(pt), pt),
                       method="bisect", ftol=self.tol, side=-1, max_iter=n_bisect)
        return root.b.data


def distance(a: Solution, b: Solution, c0: float) -> float:
    """Relative change of tip curvature and tip height between two solutions."""
    oa, ob = np.array([a.tip_curvature, a.tip_height]), np.array([b.tip_curvature, b.tip_height])
    floors = np.array([max(abs(c0), 1e-3) * 0.05, 0.05])  # 5% of C0, 1 nm (in R0 units)
    return float(np.max(np.abs(oa - ob) / (np.abs(oa) + np.abs(ob) + floors)))


@register
class Jump(Event):
    """Plain continuation left its branch: the change d of tip curvature and height over a step
    exceeds solver.jump_threshold and 3x the change the last step predicts (`prediction`).

    Located by bisection of the step on g(v) = distance(last point on the branch, v) - d0/2:
    across a fold the change stays at least the jump's size, on a smooth branch it shrinks with
    the step (the search ends once it is 0.3 d0: no fold)."""
    name = "jump"
    builtin = True

    def __init__(self, walk):
        super().__init__(walk)
        self.threshold, self.c0 = walk.jump_threshold, walk.c0

    @classmethod
    def applies(cls, walk) -> bool:
        return walk.method == "continuation"

    def change(self, a: Solution, b: Solution) -> float:
        return distance(a, b, self.c0)

    def jumped(self, d: float, predicted: Optional[float]) -> bool:
        return d > self.threshold and (predicted is None or d > 3.0 * predicted)

    def bisect(self, solve_at, lo, sol_lo: Solution, hi, sol_hi: Solution, max_iter: int, xtol: float = 0.0) -> Root:
        """The bisection of [lo, hi] (each solve warm-started from the branch side): its status
        FAILED if a solve failed, and its final bracket (a: the branch side)."""
        d0 = self.change(sol_lo, sol_hi)

        def evaluate(v, search):
            s = solve_at(v, search.a.data)
            return Probe(v, self.change(search.a.data, s) - 0.5 * d0, s) if s.converged else failed(v, s)
        return bracket(evaluate, Probe(lo, -0.5 * d0, sol_lo), Probe(hi, 0.5 * d0, sol_hi), method="bisect",
                       xtol=xtol, max_iter=max_iter, done=lambda a, b: self.change(a.data, b.data) <= 0.3 * d0)

    def persists(self, root: Root) -> bool:
        """The change across the final bracket of `bisect` is still more than half the jump."""
        d0 = self.change(root.probes[0].data, root.probes[1].data)
        return self.change(root.a.data, root.b.data) > 0.5 * d0


@register
class FoldEvent(Event):
    """A fold of the free problem between two held points of a trace: g = the stiffness
    d^2E*/dZ^2 (nan at free points), which changes sign exactly where the parameter turns
    along the curve (the free problem's KKT matrix is singular there)."""
    name = "fold"
    builtin = True

    @classmethod
    def applies(cls, walk) -> bool:
        return getattr(walk, "held", None) is not None

    def value(self, point: TracePoint) -> float:
        return point.stiffness if point.control != FREE else math.nan

    def detect(self, a: TracePoint, b: TracePoint) -> bool:
        ga, gb = self.value(a), self.value(b)
        return math.isfinite(ga) and math.isfinite(gb) and (ga > 0) != (gb > 0)

    def fold_between(self, a: TracePoint, b: TracePoint) -> Optional[TracedFold]:
        """The fold record between a and b (whose stabilities differ): the root of the stiffness
        under the current control, else under the other one; if neither finds it (a failed
        probe; a sign change through a pole of k, where a held problem loses its minimum, is
        not a root), the vertex of the parabola of the parameter in the held displacement over
        the last points (exact only to the curve's cubic term)."""
        tr = self.walk
        for control in [tr.control] + [k for k in tr.held.kinds if k != tr.control]:
            if control not in tr.held.kinds:
                continue
            res = self.stiffness_root(control, a, b)
            if res is not None:
                best, probes = res
                v, sol, slope = best.data.value, best.data.solution, best.data.dF_dv
                # the probes' secant stops at |F| <= FTOL, which pins v only to FTOL / |dF/dv|
                # (~3e-9 of a coat area near the cusp, above a tight tolerance): the fold's v
                # is iterated on to round-off at the root's z
                if slope is not None and math.isfinite(slope) and slope != 0.0:
                    eq = tr.held.equilibrium(best.x, v, sol, slope, control, ftol=0.0, rtol=1e-13)
                    if eq is not None:
                        v, sol, slope = eq.value, eq.solution, eq.dF_dv
                        probes += 1
                ends = (a.value, b.value)
                turn = "maximum" if (v - ends[0]) + (v - ends[1]) > 0 else "minimum"
                return tr.records.traced(control, best.x, v, sol, turn, probes,
                                         slope if slope is not None else float("nan"))
        trio = tr.points[-2:] + [b]
        if len(trio) == 3 and FREE not in {p.control for p in trio} and \
                (trio[1].value - trio[0].value) * (trio[2].value - trio[1].value) < 0:
            return self.parabola(trio)
        return None

    def stiffness_root(self, control: str, a: TracePoint, b: TracePoint, ztol: float = 1e-7, max_iter: int = 30):
        """(the probe at k(z) = 0 for `control` between a and b, data (v, solution, dF/dv); the
        evaluations it took) by Illinois regula falsi in z, each probe an equilibrium solve plus
        one stiffness; or None. ztol: the bracket width in Z (R0 units) that ends the search; v
        is flat at the root, so its error is ~ v'' ztol^2 (v'' ~ 1e3 nm^2 / R0^2 at C0 = 0.02 to
        0.05: < 1e-10 nm^2)."""
        held = self.walk.held
        ic = held.index(control)
        ends = []
        for p in (a, b):
            z = p.displacements[ic]
            if p.control == control and math.isfinite(p.stiffness):
                k = p.stiffness
            else:
                k, _ = held.stiffness(p.value, z, p.solution, control)
            if not math.isfinite(k):
                return None
            ends.append(Probe(z, k, HeldEquilibrium(p.value, p.solution, p.dF_dv if p.control == control else None,
                                                    0, 0.0)))
        if ends[0].x == ends[1].x or ends[0].f * ends[1].f > 0:
            return None

        def evaluate(z, search):
            lo, hi = search.a, search.b
            near = min((lo, hi), key=lambda q: abs(q.x - z))
            v_guess = lo.data.value + (hi.data.value - lo.data.value) * (z - lo.x) / (hi.x - lo.x)
            slope = near.data.dF_dv
            if slope is None:
                slope, _ = held.dF_dv(near.data.value, near.data.solution, near.x, control)
                if slope is None:
                    return failed(z)
            eq = held.equilibrium(z, v_guess, near.data.solution, slope, control)
            if eq is None:
                return failed(z)
            k, _ = held.stiffness(eq.value, z, eq.solution, control)
            if not math.isfinite(k):
                return failed(z)
            return Probe(z, k, eq)
        root = bracket(evaluate, ends[0], ends[1], method="illinois", ftol=0.0, xtol=ztol, max_iter=max_iter)
        if root.status in (RootStatus.FAILED, RootStatus.NOT_BRACKETED):
            return None
        if abs(root.best.f) > 1e-2 * max(abs(ends[0].f), abs(ends[1].f)):
            return None          # not a root: k changed sign through a pole (or did not converge)
        return root.best, root.evaluations

    def parabola(self, trio: list) -> Optional[TracedFold]:
        """The extremum of v(Z) through the last three points (Z of the control now in use; every
        point knows both, so a fold that straddles a switch of control is refined the same way)."""
        tr = self.walk
        ic = tr.held.index(tr.control)

        def evaluate(zs, search):
            s = np.array([q.x for q in search.trio])
            _, cf = vertex(s, [q.f for q in search.trio])
            near = min(search.trio, key=lambda q: abs(q.x - zs)).data
            eq = tr.held.equilibrium(zs, float(np.polyval(cf, zs - s[1])), near.solution, near.dF_dv, tr.control)
            if eq is None:
                return failed(zs)
            return Probe(zs, eq.value, TracePoint(eq.value, zs, tr.control, eq.solution, float("nan"), eq.dF_dv,
                                                  eq.solves, eq.seconds, trio[0].displacements))
        start = sorted((Probe(p.displacements[ic], p.value, p) for p in trio), key=lambda q: q.x)
        root = extremum(evaluate, start, xtol=1e-7)
        pts = list(root.trio)
        z = np.array([q.x for q in pts])
        zs, cf = vertex(z, [q.f for q in pts])
        if zs is None:
            return None
        top = min(pts, key=lambda q: abs(q.x - zs)).data

        def at_fold(f):     # a quantity of the solutions, interpolated to the fold (quadratic in z)
            return float(np.polyval(np.polyfit(z - z[1], [f(q.data.solution) for q in pts], 2), zs - z[1]))
        return tr.records.parabola(tr.control, zs, float(np.polyval(cf, zs - z[1])),
                                   "maximum" if cf[0] < 0 else "minimum", (top.value, top.solution), at_fold)


@register
class ControlSwitch(Event):
    """Which displacement a trace should hold from the last point on: the coat height gives way
    to the collar radius on the unstable branch once the collar shrinks (the neck is what snaps),
    and any control to free continuation once a fold is behind and the branch is stable again,
    moving toward scan.stop (every control is then well posed, and the free problem the cheapest
    and most robust). Acted on at the point itself (nothing to locate: a free equilibrium is the
    same point whichever control holds it)."""
    name = "control switch"
    builtin = True

    @classmethod
    def applies(cls, walk) -> bool:
        return getattr(walk, "held", None) is not None

    def target(self) -> Optional[str]:
        tr = self.walk
        if tr.control == FREE or len(tr.points) < 2:
            return None
        a, b = tr.points[-2:]
        if tr.folds and b.branch == "stable" and tr.moving_forward():
            return FREE
        if tr.control == "coat_pull" and b.branch == "unstable" and b.displacements[1] < a.displacements[1]:
            return "collar_pinch"
        return None

    def detect(self, a: TracePoint, b: TracePoint) -> bool:
        return self.target() is not None
