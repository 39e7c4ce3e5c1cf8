"""Branch tracing through folds, with stability and energy barriers (docs/tracing.md).

The coat's area-weighted mean height Zc is prescribed by a constraint (the coat-pull load
under displacement control). That turns every point of the S-curve into a constrained
minimum, and a free equilibrium is a point where the constraint's multiplier F vanishes. At
each Zc, `equilibrium` solves F(v; Zc) = 0 for the scanned scene parameter v (coat area or
C0) by a secant on warm-started solves. Zc moves monotonically along the S-curve, while v
turns back at the folds, so stepping Zc passes both folds.

One control is not enough for a whole S-curve. Past the open-branch fold the coat height
stops being a good handle: the constrained problem itself loses its minimum (its stiffness
runs to -infinity) a little beyond the fold, at 0.02 pN/nm after H(0) has risen by 3%. The
neck is what snaps, and the mean radius of a collar band just outside the coat (the
collar-pinch displacement) controls it well from there to closure, but it is not
monotone early on (the open bud first widens). So the tracer starts with the coat height
and switches to the collar radius once that shrinks steadily along the curve (or when the
coat-height control fails); a free equilibrium is the same point whichever control holds
it (F = 0), and both controls agree on the fold to 1e-9.

Stability. At fixed v, E*(Zc) (the constrained optimum) has dE*/dZc = -F, so a free
equilibrium (F = 0) is stable when the stiffness d^2E*/dZc^2 = -dF/dZc is positive (from the
KKT sensitivity, one sparse linear solve; central differences as the fallback) (the
constrained minimum itself being a minimum in every other direction, which IPOPT's
inertia correction ensures). The stiffness changes sign exactly where v(Zc) turns, at the
folds. `casmem.stability.free_inertia` checks the labels independently.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from .driver import Driver, Step
from .scene_solver import SceneSolver
from ..model import energy
from ..model.loads import LOADS
from ..model.scene import Scene
from ..result import Fold
from ..transcription.kkt import kkt_matrix
from ..transcription.solution import Solution

FTOL = 1e-10        # |F| (units of 2 pi k0 / R0) that counts as a free equilibrium
VREL_TOL = 1e-10    # relative change of v that ends the secant
# the displacements the tracer holds (dead loads under displacement control, casmem.model.loads)
CONTROLS = {"coat_pull": "coat mean height", "collar_pinch": "collar mean radius"}
assert set(CONTROLS) <= set(LOADS)


class Control:
    """One generalized displacement held by a constraint (a load with displacement control)."""

    def __init__(self, scene: Scene, kind: str):
        cfg = copy.deepcopy(scene.cfg)
        cfg["load"] = dict(cfg.get("load") or {}, type=kind, control="displacement", value=0.0,
                           band_start=None)
        self.kind = kind
        self.scene = Scene(cfg)
        self.solver = SceneSolver(self.scene)

    def stiffness(self, sol: Solution, scene: Scene, zc: float) -> float:
        """-dF/dzc at fixed scene from the KKT sensitivity (one sparse solve).

        Only the control row of the KKT system depends on zc (g = num - zc den), so
        K d(w, lam)/dzc = (0, ..., den); F = mu den with mu ~ 0 at a free equilibrium.
        The fast path's banded factorization at sol gives it when at hand (SceneSolver.load_stiffness).
        """
        fast = self.solver.load_stiffness(sol)
        if fast is not None:
            return fast
        import scipy.sparse.linalg as spl
        prob = self.solver.problem
        p, _ = self.solver.parameters(scene, zc, nodes=sol.alpha_nodes, lam_edge=sol.lam_edge)
        K, n = kkt_matrix(prob, sol.w, sol.lam_g, p)
        den = prob.load_denominator(sol.w, p)
        row = n + prob.constraint_slices["load"].start
        rhs = np.zeros(K.shape[0])
        rhs[row] = den
        with np.errstate(all="raise"):
            d = spl.spsolve(K, rhs)
        return float(-d[row] * den)

    def displacement(self, sol: Solution, scene: Scene) -> float:
        """This control's displacement of any solution (every load NLP shares the variables)."""
        p, _ = self.solver.parameters(scene, 0.0, nodes=sol.alpha_nodes)
        return self.solver.problem.load_displacement(sol.w, p)


@dataclass(frozen=True)
class TracePoint:
    """A free equilibrium on the traced curve."""
    value: float              # the scanned parameter (physical units)
    zc: float                 # the held displacement (dimensionless, R0 units)
    control: str              # which one (a key of CONTROLS)
    solution: Solution        # the constrained solution, F ~ 0
    stiffness: float          # d^2E*/dzc^2 at fixed value (dimensionless); > 0 stable
    dF_dv: float              # dF/dv at fixed zc (from the secant)
    solves: int
    seconds: float
    displacements: tuple = ()  # (coat mean height, collar mean radius), R0 units

    @property
    def branch(self) -> str:
        if self.control == "free":       # an IPOPT minimizer of the free problem
            return "stable"
        if not np.isfinite(self.stiffness):
            return "unknown"
        return "stable" if self.stiffness > 0 else "unstable"

    @property
    def converged(self) -> bool:    # what the CLI's summary counts
        return self.solution.converged


class Tracer(Driver):
    """Trace the free equilibria F(v, zc) = 0 from the free solution at scan.start
    (scan.method: trace)."""

    method = "trace"
    dz_max = 0.05          # largest step of the held displacement (R0 units: 1 nm)

    def __init__(self, scene: Scene, writer=None, progress: bool = True, on_step=None):
        super().__init__(scene, writer, progress, on_step)
        sc = scene
        if self.par is None:
            raise ValueError("tracing needs scan.parameter")
        if sc.get("load.type") is not None:
            raise ValueError("tracing holds the coat height or the neck itself: use it without a load")
        self.points: list = []
        self.barriers: list = []
        self.controls = {k: Control(sc, k) for k in CONTROLS}
        self.free_solver = SceneSolver(sc)
        self.control = "coat_pull"
        self.direction = -1.0       # deeper bud: lower coat height, then a narrower collar
        self.v_start, self.v_stop = float(sc.get("scan.start")), float(sc.get("scan.stop"))
        self.forward = math.copysign(1.0, self.v_stop - self.v_start)
        self.dv_max = abs(self.v_stop - self.v_start) / max(sc.get("scan.steps") - 1, 1)
        self.neck_stop = sc.get("scan.stop_when.neck_radius_below")
        self.max_points = 20 * sc.get("scan.steps")
        self.solves = 0
        self.dz, self.dv, self.fails = 0.25 * self.dz_max, self.dv_max, 0

    # --- one equilibrium -----------------------------------------------------------
    @property
    def ctl(self) -> Control:
        return self.controls[self.control]

    def at(self, v: float, control: Optional[str] = None) -> Scene:
        return self.controls[control or self.control].scene.with_value(self.par, v)

    def _solve(self, v, warm, zc, control=None) -> Solution:
        self.check_interrupt()
        self.solves += 1
        c = self.controls[control or self.control]
        return c.solver.solve(self.at(v, c.kind), warm, load_target=zc)

    def equilibrium(self, zc: float, v_guess: float, warm: Solution, slope: float,
                    control: Optional[str] = None, max_iter: int = 30):
        """Secant for F(v; zc) = 0. Returns (v, solution, dF/dv, solves, seconds) or None."""
        try:
            return self._equilibrium(zc, v_guess, warm, slope, control, max_iter)
        except ValueError:       # a scene the mesh cannot represent (e.g. a negative coat)
            return None

    def _equilibrium(self, zc, v_guess, warm, slope, control, max_iter):
        n0 = self.solves
        s0 = self._solve(v_guess, warm, zc, control)
        secs = s0.seconds
        if not s0.converged:
            return None
        v0, f0 = v_guess, s0.load_multiplier
        for _ in range(max_iter):
            if abs(f0) < FTOL:
                return v0, s0, slope, self.solves - n0, secs
            v1 = v0 - f0 / slope
            if abs(v1 - v0) > self.dv_max:          # a secant step this long is not local
                v1 = v0 + math.copysign(self.dv_max, v1 - v0)
            if v1 == v0 or not math.isfinite(v1):     # F is at its noise floor here
                return (v0, s0, slope, self.solves - n0, secs) if abs(f0) < 100 * FTOL else None
            s1 = self._solve(v1, s0, zc, control)
            secs += s1.seconds
            if not s1.converged:
                return None
            f1 = s1.load_multiplier
            if f1 != f0:
                slope = (f1 - f0) / (v1 - v0)
            if abs(v1 - v0) <= VREL_TOL * max(abs(v1), 1e-300) and abs(f1) < 100 * FTOL:
                return v1, s1, slope, self.solves - n0, secs
            v0, s0, f0 = v1, s1, f1
        return None

    def stiffness(self, v: float, zc: float, sol: Solution, h: float = 1e-3, control=None):
        """-dF/dzc at fixed v: the KKT sensitivity, or central differences (h in R0 units)
        if that linear solve fails."""
        c = self.controls[control or self.control]
        try:
            k = c.stiffness(sol, self.at(v, c.kind), zc)
            if math.isfinite(k):
                return k, 0.0
        except (FloatingPointError, RuntimeError, ValueError):
            pass
        fp = self._solve(v, sol, zc + h, control)
        fm = self._solve(v, sol, zc - h, control)
        if not (fp.converged and fm.converged):
            return float("nan"), fp.seconds + fm.seconds
        return -(fp.load_multiplier - fm.load_multiplier) / (2 * h), fp.seconds + fm.seconds

    def make_point(self, v, zc, sol, slope, solves, secs) -> TracePoint:
        n0 = self.solves
        k, ks = self.stiffness(v, zc, sol)
        extra = self.solves - n0         # 0 with the KKT sensitivity, 2 by differences
        disp = tuple(c.displacement(sol, c.scene.with_value(self.par, v)) for c in self.controls.values())
        sol = replace(sol, seconds=secs + ks)      # all the solves behind this point
        return TracePoint(v, zc, self.control, sol, k, slope, solves + extra, secs + ks, disp)

    # --- the curve ---------------------------------------------------------------------
    def first_point(self) -> Optional[TracePoint]:
        v = self.v_start
        free = self.ctl.solver.free_start(self.at(v))
        self.solves += 1
        if not free.converged:
            self.stopped_by = f"no free solution at {self.par} = {v:g}: {free.message}"
            return None
        zc = free.load_displacement
        slope, s1 = self.dF_dv(v, free, zc)
        return self.make_point(v, zc, free, 1.0 if slope is None else slope, 2,
                               free.seconds + s1.seconds)

    def dF_dv(self, v, sol, zc, control=None):
        """(dF/dv by a forward difference (None if that solve fails), the extra solve)."""
        dv = 1e-4 * max(abs(v), self.dv_max)
        s1 = self._solve(v + dv, sol, zc, control)
        slope = (s1.load_multiplier - sol.load_multiplier) / dv if s1.converged else None
        return slope, s1

    def predict(self, zc: float) -> float:
        """v at zc by extrapolating the last points of this control (quadratic in zc)."""
        pts = [p for p in self.points[-3:] if p.control == self.control]
        z = np.array([p.zc for p in pts])
        v = np.array([p.value for p in pts])
        deg = min(len(pts) - 1, 2)
        return float(np.polyval(np.polyfit(z - z[-1], v, deg), zc - z[-1])) if deg else float(v[-1])

    def switch(self, to: str) -> bool:
        """Hold the other displacement from the last point on (same equilibrium, F = 0)."""
        last = self.points[-1]
        idx = list(CONTROLS).index(to)
        zc = last.displacements[idx]
        res = self.equilibrium(zc, last.value, last.solution, 1.0, control=to)
        if res is None:
            return False
        v, sol, _, _, _ = res
        slope, _ = self.dF_dv(v, sol, zc, to)      # the new control's dF/dv
        if slope is None:
            return False
        hist = [p.displacements[idx] for p in self.points[-3:]]
        self.direction = math.copysign(1.0, hist[-1] - hist[0]) if len(hist) > 1 and hist[-1] != hist[0] else -1.0
        self.control = to
        k, _ = self.stiffness(v, zc, sol)
        self.points[-1] = replace(last, value=v, zc=zc, control=to, solution=sol, dF_dv=slope,
                                  stiffness=k if np.isfinite(k) else last.stiffness)
        self.dz, self.fails = 0.25 * self.dz_max, 0
        self.event(f"trace: holding the {CONTROLS[to]} from {self.par} = {v:.8g}")
        self.amend_last(self.step_of(self.points[-1]), self.loop_state())   # the record holds what is used
        return True

    def want_switch(self) -> Optional[str]:
        """Which control the next step should use (None: keep the current one).

        Coat height -> collar radius on the unstable branch (past the first fold) if the
        collar is shrinking; -> free continuation once a fold is behind and the branch is
        stable again and moving toward scan.stop (every control is then well posed, and
        the plain free problem is the cheapest and most robust).
        """
        if self.control == "free" or len(self.points) < 2:
            return None
        a, b = self.points[-2:]
        if self.folds and b.branch == "stable" and self.moving_forward():
            return "free"
        if self.control == "coat_pull" and b.branch == "unstable" and b.displacements[1] < a.displacements[1]:
            return "collar_pinch"
        return None

    def moving_forward(self) -> bool:
        a, b = self.points[-2:] if len(self.points) > 1 else (None, None)
        return a is not None and (b.value - a.value) * self.forward > 0

    def h0_jump(self, a: Solution, b: Solution) -> bool:
        """H(0) changed by more than 5% (of itself, or of C0/10 when it is small)."""
        scale = max(abs(a.tip_curvature), 0.1 * abs(self.c0))
        return abs(b.tip_curvature - a.tip_curvature) > 0.05 * scale

    def go_free(self) -> None:
        self.control = "free"
        self.event(f"trace: stable branch again; free continuation in {self.par} "
                   f"from {self.points[-1].value:.8g}")

    def event(self, text: str) -> None:
        if self.writer is not None:
            self.writer.events.append(text)

    def step_free(self, dv: float):
        """A natural-continuation step on a stable branch (None if it fails)."""
        last = self.points[-1]
        warm = last.solution
        if last.control != "free":      # drop the control's multiplier row (the last block)
            warm = replace(warm, lam_g=warm.lam_g[:-1])
        v = last.value + self.forward * dv
        self.check_interrupt()
        self.solves += 1
        sol = self.free_solver.solve(self.scene.with_value(self.par, v), warm)
        if not sol.converged:
            return None
        if self.h0_jump(last.solution, sol):   # the branch ended; IPOPT landed on another
            return None
        return TracePoint(v, float("nan"), "free", sol, float("nan"), float("nan"), 1, sol.seconds)

    def walk(self, state: Optional[dict]) -> None:
        if state is None:
            p0 = self.first_point()
            if p0 is None:
                return
            self.emit_point(p0)
        elif state.get("done"):
            return
        self.start_progress(None, len(self.points), unit="pt")
        while len(self.points) < self.max_points:
            to = self.want_switch()
            if to == "free":
                self.go_free()
            elif to is not None:
                self.switch(to)
            pt = self.step_free_point() if self.control == "free" else self.step_held_point()
            if pt is None:
                if self.stopped_by:
                    break
                continue
            if self.control != "free":
                self.check_fold(pt)
            self.emit_point(pt)
            self.bar.update(f"{self.par}={pt.value:.6g} {pt.branch}")
            if self.stopped_by:
                break
        else:
            self.stopped_by = f"{self.max_points} traced points (raise scan.steps)"
        self.finish()

    def step_free_point(self) -> Optional[TracePoint]:
        """A free continuation step (dv halved on failure); None if it failed."""
        pt = self.step_free(self.dv)
        if pt is None:
            self.dv *= 0.5
            if self.dv < 1e-6 * self.dv_max:
                self.stopped_by = (f"the stable branch cannot be followed beyond {self.par} = "
                                   f"{self.points[-1].value:.8g} (a fold that no held "
                                   f"displacement could pass?); try more mesh.intervals")
            return None
        self.stop_reached(pt)
        self.dv = min(2 * self.dv, self.dv_max)
        return pt

    def step_held_point(self) -> Optional[TracePoint]:
        """The next free equilibrium at a held displacement dz further on; None if the step
        failed (dz halved; at its floor: switch the control, go free, or stop)."""
        dz_min = 1e-6
        last = self.points[-1]
        zc = last.zc + self.direction * self.dz
        res = self.equilibrium(zc, self.predict(zc), last.solution, last.dF_dv)
        ok = res is not None
        if ok:
            v, sol, slope, nsol, secs = res
            # keep the curve resolved: limit the change in v and in H(0) per step
            if (abs(v - last.value) > self.dv_max or self.h0_jump(last.solution, sol)) and self.dz > 1e3 * dz_min:
                ok = False
        if not ok:
            self.dz *= 0.5
            self.fails += 1
            if self.dz < dz_min:
                other = "collar_pinch" if self.control == "coat_pull" else None
                if other and self.switch(other):
                    return None
                if last.branch == "stable" and self.moving_forward():
                    self.go_free()      # a stable branch needs no control
                    return None
                self.stopped_by = (f"the traced branch cannot be continued beyond {self.par} = "
                                   f"{last.value:.8g} ({CONTROLS[self.control]} "
                                   f"{last.zc * self.R0:.6g} nm); try more mesh.intervals")
            return None
        pt = self.make_point(v, zc, sol, slope, nsol, secs)
        self.stop_reached(pt)
        if nsol <= 4 and self.fails == 0:
            self.dz = min(1.5 * self.dz, self.dz_max)
        self.fails = 0
        return pt

    def finish(self) -> None:
        """The barrier table and the branch labels, once the curve is traced."""
        self.barriers = self.energy_barriers()
        if self.writer is not None:
            self.writer.meta["barriers"] = self.barriers
            self.writer.meta["equal_energy_value"] = self.equal_energy()
            self.writer.meta["branch"] = ("stable / unstable: sign of d^2E*/dZ^2 at fixed " + self.par +
                                          ", Z the held displacement (coat mean height or collar "
                                          "mean radius); unknown: the stiffness solves failed")

    def stop_reached(self, pt: TracePoint) -> bool:
        # the unstable branch runs back past scan.start: only the far end (or a sign
        # change of the parameter) ends the trace
        if (pt.value - self.v_stop) * self.forward > 0 or pt.value * self.v_start < 0:
            self.stopped_by = f"{self.par} reached the end of the scan ({self.v_stop:g}) at {pt.value:.6g}"
            return True
        neck = pt.solution.neck_radius()
        if self.neck_stop is not None and neck is not None and neck * self.R0 < self.neck_stop:
            self.stopped_by = f"neck radius below {self.neck_stop:g} nm at {self.par} = {pt.value:.6g}"
            return True
        return False

    # --- folds -------------------------------------------------------------------------
    def check_fold(self, pt: TracePoint) -> None:
        """v turns between the last two points and `pt` (same control): refine the turning
        point. The fold is recorded with `pt`, so an interrupted run cannot lose it."""
        if len(self.points) < 2:
            return
        a, b, c = self.points[-2], self.points[-1], pt
        if (b.value - a.value) * (c.value - b.value) >= 0:
            return
        if "free" in (a.control, b.control, c.control):
            return
        self.add_fold(self.refine_fold(a, b, c))

    def refine_fold(self, a: TracePoint, b: TracePoint, c: TracePoint, xtol: float = 1e-7) -> Fold:
        """Extremum of v(zc) on [a.zc, c.zc] by successive parabolic interpolation.

        zc is the displacement of the control now in use (every point knows both), so a
        fold that straddles a switch of control is refined the same way.
        """
        ic = list(CONTROLS).index(self.control)
        a, b, c = (replace(p, zc=p.displacements[ic]) for p in (a, b, c))
        pts = [a, b, c]
        for _ in range(12):
            z = np.array([p.zc for p in pts])
            v = np.array([p.value for p in pts])
            cf = np.polyfit(z - z[1], v, 2)
            if cf[0] == 0:
                break
            zs = z[1] - cf[1] / (2 * cf[0])
            if not (min(z) < zs < max(z)) or min(abs(zs - z)) < xtol:
                break
            near = min(pts, key=lambda p: abs(p.zc - zs))
            res = self.equilibrium(zs, float(np.polyval(cf, zs - z[1])), near.solution, near.dF_dv)
            if res is None:
                break
            v_, s_, sl_, n_, t_ = res
            new = TracePoint(v_, zs, self.control, s_, float("nan"), sl_, n_, t_, a.displacements)
            # keep the three points nearest the extremum, in zc order
            pts = sorted(sorted(pts + [new], key=lambda p: abs(p.zc - zs))[:3], key=lambda p: p.zc)
        z = np.array([p.zc for p in pts])
        v = np.array([p.value for p in pts])
        cf = np.polyfit(z - z[1], v, 2)
        zs = z[1] - cf[1] / (2 * cf[0])
        top = min(pts, key=lambda p: abs(p.zc - zs))
        sol = top.solution
        dim, kbt = self.scene.dimensionless(), self.scene.kbt

        def at_fold(f):     # a quantity of the solutions, interpolated to the fold (quadratic in zc)
            return float(np.polyval(np.polyfit(z - z[1], [f(p.solution) for p in pts], 2), zs - z[1]))
        return Fold(
            parameter=self.par, kind="traced", turn="maximum" if cf[0] < 0 else "minimum",
            value=float(np.polyval(cf, zs - z[1])),
            held=CONTROLS[self.control], held_displacement_nm=float(zs * self.R0),
            tip_curvature_per_nm=at_fold(lambda s: s.tip_curvature) / self.R0,
            tip_height_nm=at_fold(lambda s: s.tip_height) * self.R0,
            neck_radius_nm=None if sol.neck_radius() is None else sol.neck_radius() * self.R0,
            energy_total_kBT=float(energy.to_kBT(at_fold(lambda s: s.energies["total"]), dim, kbt)),
            energy_bending_H2_kBT=float(energy.to_kBT(at_fold(lambda s: s.energies["bending_H2"]), dim, kbt)),
            value_nearest_solution=top.value,
            note="turning point of the traced equilibrium curve; the stability changes here")

    # --- energy barrier ----------------------------------------------------------------
    def segments(self):
        """Split the points at the folds into monotone-in-v segments."""
        segs, cur = [], [self.points[0]]
        for p in self.points[1:]:
            if len(cur) >= 2 and (cur[-1].value - cur[-2].value) * (p.value - cur[-1].value) < 0:
                segs.append(cur)
                cur = [cur[-1]]
            cur.append(p)
        segs.append(cur)
        return segs

    def equal_energy(self) -> Optional[float]:
        """The value where the open and closed branches have equal total energy (None if
        they do not cross in the bistable range)."""
        rows = self.energy_barriers(n=201)
        if not rows:
            return None
        d = np.array([r["open_total_kBT"] - r["closed_total_kBT"] for r in rows])
        v = np.array([r["value"] for r in rows])
        i = np.nonzero(np.diff(np.sign(d)))[0]
        if not len(i):
            return None
        i = i[0]
        return float(v[i] - d[i] * (v[i + 1] - v[i]) / (d[i + 1] - d[i]))

    def energy_barriers(self, n: int = 7) -> list:
        """Across the bistable range: energies of the open, unstable and closed branches.

        barrier = E(unstable) - E(open) of the same functional (the total energy) at equal v;
        the paper's comparison of branches uses int k H^2 dA (bending_H2), reported alongside.
        """
        segs = self.segments()
        if len(segs) < 3 or len(self.folds) < 2:
            return []
        lo = max(min(p.value for p in s) for s in segs[:3])
        hi = min(max(p.value for p in s) for s in segs[:3])
        if not lo < hi:
            return []
        dim, kbt = self.scene.dimensionless(), self.scene.kbt
        out = []
        for v in np.linspace(lo, hi, n + 2)[1:-1]:
            row = {"parameter": self.par, "value": float(v)}
            for name, seg in zip(("open", "unstable", "closed"), segs[:3]):
                vs = np.array([p.value for p in seg])
                order = np.argsort(vs)
                for key in ("total", "bending_H2"):
                    e = energy.to_kBT(np.array([p.solution.energies[key] for p in seg]), dim, kbt)
                    row[f"{name}_{key}_kBT"] = float(np.interp(v, vs[order], e[order]))
                h = np.array([p.solution.tip_curvature for p in seg]) / self.R0
                row[f"{name}_tip_curvature_per_nm"] = float(np.interp(v, vs[order], h[order]))
            row["barrier_total_kBT"] = row["unstable_total_kBT"] - row["open_total_kBT"]
            row["barrier_bending_H2_kBT"] = row["unstable_bending_H2_kBT"] - row["open_bending_H2_kBT"]
            out.append(row)
        return out

    # --- records ----------------------------------------------------------------------------
    def loop_state(self) -> dict:
        """What the walk carries from one point to the next (JSON-able): with the points
        themselves (their step records) it is all a resumed trace needs."""
        return {"control": self.control, "direction": self.direction, "dz": self.dz, "dv": self.dv,
                "fails": self.fails, "solves": self.solves, "stopped_by": self.stopped_by,
                "done": bool(self.stopped_by)}

    def step_of(self, pt: TracePoint) -> Step:
        sol = replace(pt.solution, seconds=pt.seconds)
        held = CONTROLS.get(pt.control, "nothing (free continuation)")
        meta = {"solves": pt.solves, "held": held, "control": pt.control, "held_displacement_nm": pt.zc * self.R0,
                "zc": pt.zc, "stiffness": pt.stiffness, "dF_dv": pt.dF_dv, "branch": pt.branch,
                "displacements": list(pt.displacements)}
        return Step(pt.value, self.scene.with_value(self.par, pt.value), sol, flag="held: " + held,
                    branch=pt.branch, meta=meta)

    def emit_point(self, pt: TracePoint) -> None:
        self.points.append(pt)
        self.emit(self.step_of(pt), self.loop_state())

    def restore(self, records: list) -> dict:
        """The points and the walk's state from the step records (each point's Solution bit
        for bit), so a resumed trace takes the same steps as an uninterrupted one."""
        self.steps = self.restored_steps(records)
        for rec, step in zip(records, self.steps):
            m = rec["meta"]
            self.points.append(TracePoint(step.value, m["zc"], m["control"], step.solution, m["stiffness"],
                                          m["dF_dv"], m["solves"], m["seconds"], tuple(m["displacements"])))
        st = records[-1]["state"]
        self.control, self.direction, self.dz, self.dv = st["control"], st["direction"], st["dz"], st["dv"]
        self.fails, self.solves, self.stopped_by = st["fails"], st["solves"], st["stopped_by"]
        return st
