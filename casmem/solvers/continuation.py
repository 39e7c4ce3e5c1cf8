"""Natural-parameter continuation over any numeric config key (scan.method: continuation).

Each step re-solves the same NLP warm-started from the previous solution. A step that fails is
retried in halved sub-steps (a step controller, casmem.solvers.core.steps). A step that fails
even so, or whose result jumps (the `jump` event: the tip curvature or height changes much more
than the previous step predicts), is traced (casmem.solvers.trace.local_trace, from the last
converged solution to the step's value: both folds located at the root of the stiffness,
landing on the other branch or on its neck stop) for coat growth (coat area or C0, upward, no
load); other scans, or a trace that does not get there, bisect the step for the fold, then jump
to another branch. Folds are recorded, never silently joined.

The neck stop (the `neck stop` event, scan.stop_when.neck_radius_below) applies on every
sub-step and is landed on to 1e-4 nm in the neck radius (core.events.NECK_TOL_NM; docs/tracing.md).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import NamedTuple, Optional

import numpy as np

from .core.events import watched
from .core.folds import FoldRecords
from .core.held import free_point
from .core.roots import RootStatus
from .core.steps import StepController
from .control import COARSEN, MARGIN, Outcome
from .driver import Driver, Reached, Step
from .scene_solver import SceneSolver
from ..model import energy
from ..model.scene import Scene, scan_values
from .outcomes import StepFlag, Stop, StopReason
from ..transcription.mesh import MAX_INTERVALS, size_at_least
from ..transcription.solution import Solution

# Landing check near closure. A step that narrows the neck by more than COARSE_NECK_RATIO to
# below LANDING_NECK_NM (where the checks already call the bud "pinching off") can land on a
# discrete minimum that depends on the path (docs/tracing.md): such a step is compared with the
# same step taken in LANDING_SUBSTEPS sub-steps, the lower energy kept, and the result re-solved
# on twice the intervals; a difference is flagged on the row.
LANDING_NECK_NM = 2.0
COARSE_NECK_RATIO = 2.0
LANDING_SUBSTEPS = 8
# a step that fails from a neck below this is the neck closing, not a fold (past closure the
# model, without self-contact, has no equilibrium)
CLOSING_NECK_NM = 2 * LANDING_NECK_NM


@dataclass
class LoopState:
    """Everything the scan loop carries from one step to the next (JSON-able).

    The warm start itself is the Solution of step `prev_k`; `prev_d`/`prev_h` are the
    last change and step size that predict the next change (the jump test).
    """
    next_k: int = 0
    prev_k: Optional[int] = None
    prev_v: Optional[float] = None
    prev_d: Optional[float] = None
    prev_h: Optional[float] = None
    fails: int = 0
    stopped_by: str = ""
    stop_reason: Optional[str] = None   # a StopReason value when stopped_by is set
    done: bool = False
    barriers: Optional[list] = None    # the energy barriers of the last traced bistable range
    equal_energy: Optional[float] = None   # where its open and closed branches have equal energy


COARSE_TRACE = 4     # a traced jump walks on the starting mesh once the walk has this many times its intervals


class Landing(NamedTuple):
    """A candidate minimum of a landing step, re-solved on twice the intervals."""
    unresolved: bool          # the refined model has no minimum like it (not mesh converged)
    energy: float
    name: str
    solution: Solution
    refined: str              # the refined neck, as text


class Continuation(Driver):
    """Natural-parameter continuation of the scene's scan (a single solve without a scan)."""

    method = "continuation"

    def __init__(self, scene, sink=None, progress: bool = True, on_step=None):
        super().__init__(scene, sink, progress, on_step)
        self._prev: Optional[Solution] = None    # the warm start: the last converged solution
        self._solvers: dict = {}
        self.max_halvings = scene.get("solver.max_halvings")
        self.jump_threshold = scene.get("solver.jump_threshold")
        self.neck_stop = scene.get("scan.stop_when.neck_radius_below")
        self.barriers: list = []
        self.equal_energy: Optional[float] = None
        self.trace_notes: list = []        # what traced steps did (run.json events)
        self.records = FoldRecords(self.scene, self.error_control)
        self.events = watched(self)
        self.neck = self.events.get("neck stop")
        self.jumps = self.events["jump"]

    @property
    def solver(self) -> SceneSolver:
        """The scene solver of the mesh the error control is at (one per size, kept)."""
        n = self.scene.get("mesh.intervals")
        if n not in self._solvers:
            self._solvers[n] = SceneSolver(self.scene, keep_nodes=self.error_control.adaptive)
        return self._solvers[n]

    def on_mesh(self, sol: Solution) -> None:
        """The walk continues on sol's mesh size (the error control moved it)."""
        self.scene = self.scene.with_intervals(sol.structure.intervals)
        self.error_control.intervals = sol.structure.intervals

    def solve_on(self, scene: Scene, warm: Solution, nodes) -> Solution:
        """The error control's re-solve: scene (on its mesh size) on `nodes` from warm."""
        self.check_interrupt()
        n = scene.get("mesh.intervals")
        if n not in self._solvers:
            self._solvers[n] = SceneSolver(scene, keep_nodes=self.error_control.adaptive)
        return self._solvers[n].solve_on(scene, warm, nodes)

    def controlled(self, step: Step, k: int) -> Step:
        """A converged step under the error control (casmem.solvers.control): estimated, and
        re-solved on a mesh placed where the error is while its estimate is above the margin
        (or on a coarser one while it has been far below). The walk continues on the mesh kept."""
        ctl = self.error_control
        est = self.control_estimate(step, k)
        if est is None:
            return step
        done = [e for _, e in self.estimates_done(k)[-1:]] + [est.worst]
        coarsen = len(done) == 2 and all(np.isfinite(done)) and max(done) < COARSEN * ctl.tol
        if not coarsen and np.isfinite(est.worst) and est.worst <= MARGIN * ctl.tol:
            step.estimate = est
            return step
        out = ctl.improve(step.scene, step.solution, est, self.solve_on, self.estimate_of, coarsen=coarsen)
        step.estimate, step.control_note = out.estimate, out.note
        if out.changed:
            step.solution = replace(out.solution, seconds=step.solution.seconds + out.solution.seconds)
            self.on_mesh(out.solution)
            step.scene = self.scene_at(step.value)
            step.meta["mesh_rounds"] = out.rounds
        return step

    def on_this_mesh(self, v, sol: Solution, like: Solution) -> Solution:
        """sol (at v) on the mesh of `like` (the nodes kept, moved to v's coat edge), when the
        error control changed the mesh between them: the neck stop is landed on one mesh.
        Without the control (a fixed mesh, a vesicle's own meshes) sol is kept as it is."""
        if not self.error_control.adaptive or (
                sol.structure == like.structure and np.array_equal(sol.alpha_nodes, like.alpha_nodes)):
            return sol
        sc = self.scene_at(v)
        nodes, _ = self.solver.nodes_for(sc, like)
        out = self.solver.solve_on(sc, sol, nodes)
        return out if out.converged else sol

    # ------------------------------------------------------------------
    def solve_at(self, value, warm: Optional[Solution]) -> Solution:
        self.check_interrupt()
        return self.solver.solve(self.scene_at(value), warm)

    def past_neck_stop(self, sol: Solution) -> bool:
        return self.neck is not None and self.neck.past(sol)

    def advance(self, v0, sol0: Optional[Solution], v1, neck_rule: bool = True) -> Step:
        """From a converged (v0, sol0) to v1, halving the step on failure.

        With neck_rule, a sub-step whose neck is already below the neck stop ends the step
        there (its value; `reached` the sub-step before it), so the stop rule sees every
        sub-step (a 4-step scan to 40,000 nm^2 would otherwise pass the 5 nm neck on a
        sub-step and fail at 40,000)."""
        if sol0 is None:
            sol = self.solve_at(v1, None)
            return Step(v1, self.scene_at(v1), sol)
        cur_v, cur = v0, sol0
        ctl = StepController(v1 - v0, max_rejections=self.max_halvings)   # halved on failure, never grown
        substeps = 0
        secs = 0.0
        iters = 0
        while True:
            trial = v1 if abs((v1 - cur_v)) <= abs(ctl.h) * (1 + 1e-12) else cur_v + ctl.h
            s = self.solve_at(trial, cur)
            substeps += 1
            secs += s.seconds
            iters += max(s.iterations, 0)
            if s.converged:
                if neck_rule and trial != v1 and self.past_neck_stop(s):
                    st = Step(trial, self.scene_at(trial), replace(s, seconds=secs, iterations=iters),
                              substeps, ctl.rejections)
                    st.reached = Reached(cur_v, cur)
                    return st
                cur_v, cur = trial, s
                ctl.accept(grow=False)
                if trial == v1:
                    return Step(v1, self.scene_at(v1), replace(cur, seconds=secs, iterations=iters),
                                substeps, ctl.rejections)
            else:
                ctl.reject()
                if ctl.exhausted:
                    msg = (f"{s.message} (after {ctl.rejections - 1} step halvings from "
                           f"{self.par} = {cur_v:.6g}; raise solver.max_halvings or use more scan.steps)")
                    st = Step(v1, self.scene_at(v1), replace(s, seconds=secs, iterations=iters, message=msg),
                              substeps, ctl.rejections)
                    st.reached = Reached(cur_v, cur)
                    return st

    def jump(self, sol_last: Solution, v1) -> Optional[Solution]:
        """The branch ended before v1: find the solution at v1 on another branch.

        First a long IPOPT run from the last solution (its globalization descends to
        the neighbouring minimum), then a cold start from the flat disk.
        """
        sc = self.scene_at(v1)
        long = SceneSolver(sc, max_iter=1000)
        self.check_interrupt()
        s = long.solve(sc, sol_last)
        if s.converged:
            return s
        # a kick: more spontaneous curvature closes the bud, then relax C0 back
        c0 = sc.get("coat.spontaneous_curvature")
        warm = sol_last
        for f in (1.3, 1.15, 1.05, 1.0):
            self.check_interrupt()
            s = long.solve(sc.with_value("coat.spontaneous_curvature", c0 * f), warm)
            if not s.converged:
                break
            warm = s
        else:
            return s
        self.check_interrupt()
        s = long.solve(sc, None)
        return s if s.converged else None

    # --- traced steps ---------------------------------------------------------------------
    def can_trace(self) -> bool:
        """The tracer follows coat growth (area or C0, upward, no load) through folds, and a
        vesicle's reduced volume or spontaneous curvature either way."""
        sc = self.scene
        if sc.vesicle:
            from ..model.config import VESICLE_TRACEABLE
            return self.par in VESICLE_TRACEABLE and sc.get("load.type") is None
        return (self.par in ("coat.area", "coat.spontaneous_curvature") and sc.get("load.type") is None
                and sc.get("scan.stop") > sc.get("scan.start") and sc.get("coat.spontaneous_curvature") > 0)

    def traced_step(self, v0, sol0: Solution, v1, step: Step) -> Optional[Step]:
        """The step from a converged (v0, sol0) to v1 that plain continuation could not take (or
        took with a jump), traced with a held displacement (casmem.solvers.trace).

        The trace follows the equilibrium curve from v0: through the open-branch fold (at the
        root of the stiffness), down the unstable branch, through the closed-branch fold and
        along the stable branch it reaches, to v1 or to the neck stop, whichever comes first.
        Without a fold on the way (a fast but smooth change, e.g. a closing neck) it stays on
        the first branch. Folds are recorded (their exact values, both turns) and the energy
        barriers kept. Returns the Step at v1 (flag jump after a fold) or at the neck stop
        (flag stop), or None if the trace did not get there (the caller falls back to `jump`).
        The trace is a sub-walk inside one step: nothing of it is recorded until the step is,
        so a resumed run retraces it from the same record, bit for bit.
        """
        if not self.can_trace():
            return None
        neck0 = sol0.neck_radius()
        if neck0 is not None and neck0 * self.R0 < LANDING_NECK_NM:
            self.trace_notes.append(f"not traced from {self.par} = {v0:.8g}: the neck ({neck0 * self.R0:.3g} nm) is "
                                    f"pinching off")
            return None
        hist = []
        for s_ in self.steps:            # the current branch's earlier solutions (barriers)
            if StepFlag.JUMP in s_.flags:
                hist = []
            if s_.solution.converged and s_.value is not None:
                hist.append((s_.value, s_.solution))
        tr = self.local_trace(v0, sol0, v1, hist)
        if tr is None:
            return None
        if not tr.points or tr.stop is None or tr.stop.reason not in (StopReason.REACHED, StopReason.NECK):
            self.trace_notes.append(f"trace from {self.par} = {v0:.8g} toward {v1:.8g} did not get there "
                                    f"({len(tr.points)} points, {len(tr.folds)} fold(s)): {tr.stopped_by}")
            return None
        last = tr.points[-1]
        at_stop = tr.stop.reason is StopReason.NECK
        land_v = last.value if at_stop else v1
        if last.control == "free" and last.value == land_v:
            land = last.solution
        else:
            land = self.solve_at(land_v, last.free_solution())
            if not land.converged:
                self.trace_notes.append(f"trace from {self.par} = {v0:.8g} toward {v1:.8g}: the free solve at "
                                        f"{land_v:.8g} failed ({land.message})")
                return None
        secs = step.solution.seconds + sum(p.seconds for p in tr.points)
        flags = ((StepFlag.JUMP,) if tr.folds else ()) + ((StepFlag.STOP,) if at_stop else ())
        for f in tr.folds:               # the one the followed branch ends at carries the jump
            self.add_fold(self.records.landed(f, land_v, land))
        if len(tr.folds) >= 2:
            self.barriers, self.equal_energy = tr.barriers, tr.equal_energy()
        self.trace_notes.append(f"traced from {self.par} = {v0:.8g} toward {v1:.8g}: {len(tr.points)} points, "
                                f"{tr.solves} solves, {len(tr.folds)} fold(s); {tr.stopped_by}")
        return Step(land_v, self.scene_at(land_v), replace(land, seconds=secs), step.substeps + tr.solves,
                    step.halvings, flags=flags)

    def local_trace(self, v0, sol0: Solution, v1, hist: list):
        """The traced step's trace (casmem.solvers.trace.local_trace), or None if the scene cannot
        be traced. Under the error control it walks on the control's starting mesh when the walk
        has refined past it: its points are not rows, its folds are located again on the walk's
        mesh and estimated there, and the landing is re-solved on the walk's mesh (measured on the
        intermediate scene at 1e-9: the trace on 384-640 intervals was 7.6 s of a 13 s run). A
        trace that lands on the neck stop is walked again on the walk's mesh (the stop is landed on
        the mesh of the row)."""
        from .trace import local_trace
        ctl, n = self.error_control, self.scene.get("mesh.intervals")
        # (only where the walk's mesh is much finer: moving the folds onto it costs ~0.3 s each,
        # and a coarse trace takes more points: intermediate scene at 1e-4, 94 points and 639
        # solves on the starting 20 x 4 against a walk on 40 x 4)
        if ctl.adaptive and not ctl.vesicle and COARSE_TRACE * ctl.start_intervals <= n:
            coarse = self.scene.with_intervals(ctl.start_intervals)
            start = self.solve_on(coarse.with_value(self.par, v0), sol0, None)
            if start.converged:
                try:
                    tr = local_trace(coarse, (v0, start), v1, hist, self.interrupts, ctl, fold_intervals=n)
                except ValueError:
                    tr = None
                if tr is not None and tr.stop is not None and tr.stop.reason is StopReason.REACHED:
                    return tr
        try:
            return local_trace(self.scene, (v0, sol0), v1, hist, self.interrupts, ctl)
        except ValueError:
            return None

    def persists(self, lo, sol_lo: Solution, hi, sol_hi: Solution, max_bisect: int = 8) -> bool:
        """Does the change from sol_lo to sol_hi persist under bisection (the solver landed on
        another branch, or the branch changes faster than a square root: a fold or a closing
        neck), rather than shrink with the step (a smooth branch, e.g. a coarse first step)?
        The cheap test before a traced step: a smooth change is told in two or three solves.
        An unsolvable midpoint counts as persisting (the trace will tell)."""
        root = self.jumps.bisect(self.solve_at, lo, sol_lo, hi, sol_hi, max_iter=max_bisect)
        return root.status is RootStatus.FAILED or self.jumps.persists(root)

    def locate_fold(self, lo, sol_lo: Solution, hi, sol_hi: Solution, max_bisect: int = 16):
        """Bisect [lo, hi] for the jump (to a width of 2^-max_bisect of it); return (is_fold,
        lo, sol_lo, hi, sol_hi) of the final bracket. A jump inside the bracket keeps the change
        across it at least the jump's size, so once the change has shrunk to 0.3 d0 (a smooth
        change, as `persists` tells) the answer is no fold: the bisection stops there."""
        root = self.jumps.bisect(self.solve_at, lo, sol_lo, hi, sol_hi, max_iter=max_bisect + 1,
                                 xtol=abs(hi - lo) * 2.0 ** -max_bisect)
        return self.jumps.persists(root), root.a.x, root.a.data, root.b.x, root.b.data

    # ------------------------------------------------------------------
    def values(self) -> np.ndarray:
        return scan_values(self.scene) if self.par is not None else np.array([np.nan])

    def planned_steps(self) -> int:
        return len(self.values())

    def walk(self, st: Optional[LoopState]) -> None:
        values = self.values()
        st = st or LoopState()
        if not st.done:
            self.start_progress(len(values), st.next_k)
        while not st.done:
            self.check_interrupt()
            k = st.next_k
            v = None if np.isnan(values[k]) else float(values[k])
            step, st = self.take_step(k, v, st, last=k == len(values) - 1)
            self.stop = stop_of(st)
            self.emit(step, asdict(st))
            sol = step.solution
            self.bar.update(f"{self.par}={v:.5g} H0={sol.tip_curvature / self.R0:.4g}/nm"
                            if sol.converged and v is not None else "")

    def cold_on_finer(self, step: Step, v) -> Step:
        """A cold solve that failed on the error control's starting mesh, tried again on twice and
        four times its intervals: the cheapest mesh of the table for a loose tolerance can be too
        coarse for a cold start (a 1,600 nm patch at 0.2 pN/nm on 44 x 6 ended on a meridian
        through the axis). The walk continues on the mesh that converged."""
        ctl = self.error_control
        if not ctl.adaptive:
            return step
        n0 = self.scene.get("mesh.intervals")
        for factor in (2, 4):
            n = size_at_least(factor * n0)
            self.scene, ctl.intervals = self.scene.with_intervals(n), n
            retry = self.advance(None, None, v)
            if retry.solution.converged:
                return retry
        self.scene, ctl.intervals = self.scene.with_intervals(n0), n0
        return step

    def take_step(self, k: int, v, st: LoopState, last: bool):
        """Step k of the scan from loop state `st`: the Step to record and the next state."""
        prev_v, prev, prev_k = st.prev_v, self._prev, st.prev_k
        step = self.advance(prev_v, prev, v)
        if prev is None and not step.solution.converged:
            step = self.cold_on_finer(step, v)
        prev_d, prev_h = st.prev_d, st.prev_h
        if not step.solution.converged and prev is not None and step.halvings > self.max_halvings:
            step = self.past_failure(step, v)
            prev_d = prev_h = None
        elif step.solution.converged and prev is not None:
            step, prev_d, prev_h = self.jump_test(step, prev_v, prev, prev_d, prev_h)
        if step.solution.converged and prev is not None:
            step = self.landing_check(step, prev_v, prev)
        step = self.controlled(step, k)
        sol = step.solution
        stop, fails = None, st.fails
        if sol.converged:
            fails = 0
            step, stop = self.neck_rule(step, prev_v, prev)
            if stop is None and prev is not None and step.value is not None and StepFlag.JUMP not in step.flags:
                stop = self.check_events(free_point(prev_v, prev), free_point(step.value, step.solution))
            if stop is None:
                prev_k, prev_v, prev = k, step.value, sol
        else:
            fails += 1
            if fails >= 3:
                stop = Stop(StopReason.FAILURES, f"3 consecutive failed steps (last at {self.par} = {v:.6g})")
        self._prev = prev
        nxt = LoopState(next_k=k + 1, prev_k=prev_k, prev_v=prev_v, prev_d=prev_d, prev_h=prev_h,
                        fails=fails, stopped_by="" if stop is None else stop.message,
                        stop_reason=None if stop is None else stop.reason.value, done=stop is not None or last,
                        barriers=self.barriers or None, equal_energy=self.equal_energy)
        return step, nxt

    def landing_check(self, step: Step, prev_v, prev: Solution) -> Step:
        """A step onto a nearly closed neck (below LANDING_NECK_NM): is it an equilibrium of the
        model, and the lowest one the path can reach?

        The solution is re-solved on twice the intervals (warm-started from it): if the neck
        moves by more than 1% or the refined solve fails, it is a discrete minimum the model
        does not support (flag 'unresolved', e.g. a coat at the closed-bud area 4 pi / C0^2).
        A coarse step (the neck narrowed by more than COARSE_NECK_RATIO) is also taken in
        LANDING_SUBSTEPS sub-steps from the last point; if that lands on another minimum, the
        row keeps the mesh-converged one, else the lower in energy (flag 'landing'; the message
        gives both)."""
        sol, v = step.solution, step.value
        neck, neck0 = sol.neck_radius(), prev.neck_radius()
        if v is None or prev_v is None or StepFlag.STOP in step.flags or neck is None \
                or neck * self.R0 >= LANDING_NECK_NM:
            return step
        if self.past_neck_stop(sol) and StepFlag.JUMP not in step.flags:
            return step                     # the neck stop replaces it by its crossing
        dim = self.scene.dimensionless()
        E = lambda s_: float(energy.to_kBT(s_.energies["total"], dim, self.scene.kbt))
        secs = 0.0
        cands = [("this step", sol)]
        if neck0 is None or neck0 > COARSE_NECK_RATIO * neck:
            other, secs = self._landing_substeps(prev_v, prev, v, sol, E)
            if other is not None:
                cands.append((f"{LANDING_SUBSTEPS} sub-steps", other))
        rows, n2, secs = self._refined_landings(v, cands, E, secs)
        keep, flags, notes = self._landing_verdict(rows, n2)
        keep = replace(keep, seconds=sol.seconds + secs)
        if not notes:
            return replace(step, solution=keep)
        msg = "; ".join(notes)
        return replace(step, solution=replace(keep, message=f"{keep.message}; {msg}" if keep.message else msg)
                       ).flagged(*flags)

    def _landing_substeps(self, prev_v, prev: Solution, v, sol: Solution, E):
        """The step retaken in LANDING_SUBSTEPS sub-steps from the last point: (its solution if
        it reaches v on another minimum than sol (neck or energy differ), else None; seconds)."""
        secs = 0.0
        cur_v, cur = prev_v, prev
        for t in np.linspace(prev_v, v, LANDING_SUBSTEPS + 1)[1:]:
            st = self.advance(cur_v, cur, float(t), neck_rule=False)
            secs += st.solution.seconds
            if not st.solution.converged:
                break
            cur_v, cur = float(t), st.solution
        other = cur_v == v and (abs(cur.neck_radius() - sol.neck_radius()) * self.R0 > 1e-3
                                or abs(E(cur) - E(sol)) > 1e-6 * abs(E(sol)))
        return (cur if other else None), secs

    def _refined_landings(self, v, cands: list, E, secs: float):
        """Each (name, solution) candidate re-solved on twice the intervals, warm-started from
        it: (rows (not mesh converged, energy, name, solution, the refined neck as text), sorted
        mesh-converged first then by energy; the refined intervals; secs plus the solve seconds)."""
        rows, n2 = [], 0
        for name, c in cands:
            self.check_interrupt()
            # twice the candidate's own intervals (the error control may have moved the mesh
            # away from mesh.intervals: twice that could be coarser than the candidate)
            n2 = min(2 * c.structure.intervals, MAX_INTERVALS)
            if n2 <= c.structure.intervals:
                rows.append(Landing(False, E(c), name, c, "not re-solved (the largest mesh)"))
                continue
            at = self.scene_at(v).with_intervals(n2)
            # a minimum the refined model does not have takes IPOPT its whole budget to refuse
            fine_sc = Scene(dict(at.cfg, solver=dict(at.cfg["solver"], max_iter=min(at.get("solver.max_iter"), 200))))
            ref = SceneSolver(fine_sc).solve(fine_sc, c)
            secs += ref.seconds
            n_ref = ref.neck_radius() if ref.converged else None
            ok = n_ref is not None and abs(n_ref - c.neck_radius()) <= 1e-2 * c.neck_radius()
            on2 = f"{n_ref * self.R0:.4g} nm" if n_ref is not None else "no solution"
            rows.append(Landing(not ok, E(c), name, c, on2))
        rows.sort(key=lambda r: (r.unresolved, r.energy))
        return rows, n2, secs

    def _landing_verdict(self, rows: list, n2: int):
        """(the solution kept: the first row; the flags and notes for the step's record)."""
        bad, _, name, keep, on2 = rows[0]
        notes, flags = [], []
        if len(rows) > 1:
            flags.append(StepFlag.LANDING)
            notes.append("two minima: " + "; ".join(
                f"{r.name} neck {r.solution.neck_radius() * self.R0:.4g} nm, E {r.energy:.6g} kBT (on {n2} "
                f"intervals: {r.refined})" for r in sorted(rows, key=lambda r: r.name != "this step"))
                + f"; kept {name} (" + ("mesh converged" if not bad and rows[1].unresolved else "lower energy") + ")")
        if bad:
            flags.append(StepFlag.UNRESOLVED)
            notes.append(f"not mesh converged: on {n2} intervals the neck is {on2} (here "
                         f"{keep.neck_radius() * self.R0:.4g} nm): a discrete minimum the model does not support")
        return keep, flags, notes

    def past_failure(self, step: Step, v) -> Step:
        """The step could not be completed even in tiny sub-steps: the branch ends (a fold)
        between the last reachable value and v. Traced from there when the tracer applies,
        else a jump to another branch (the fold only bracketed). The Step to record."""
        reached = step.reached
        neck = reached.solution.neck_radius() if reached.solution is not None else None
        if neck is not None and neck * self.R0 < CLOSING_NECK_NM:
            msg = (f"{step.solution.message}; the neck was {neck * self.R0:.3g} nm at {self.par} = "
                   f"{reached.value:.8g} and closing: past closure the model (no self-contact) has no "
                   f"equilibrium (not a fold); stop the scan with scan.stop_when.neck_radius_below")
            return replace(step, solution=replace(step.solution, message=msg)).flagged(StepFlag.CLOSING)
        traced = self.traced_step(*reached, v, step)
        if traced is not None:
            return traced
        other = self.jump(reached.solution, v)
        if other is None:
            return step
        self.add_fold(self.records.bracketed(
            reached.value, reached.solution, v, other,
            note="continuation could not pass this value: the branch ends at a fold; the "
                 "solver jumped to another branch (not traced: the fold is only bracketed)"))
        return Step(v, self.scene_at(v), replace(other, seconds=step.solution.seconds + other.seconds),
                    step.substeps + 1, step.halvings, flags=(StepFlag.JUMP,))

    def jump_test(self, step: Step, prev_v, prev: Solution, prev_d, prev_h):
        """A change much larger than the last step predicts is traced (or, where the tracer does
        not apply, bisected for a fold; flagged 'jump'). Returns the Step to record and the
        (change, step size) that predict the next change."""
        v = step.value
        d = self.jumps.change(prev, step.solution)
        h = (v - prev_v) if v is not None else 0.0
        pred = prev_d * abs(h / prev_h) if prev_d is not None and prev_h else None
        if self.jumps.jumped(d, pred):
            neck = step.solution.neck_radius()
            if neck is not None and neck * self.R0 < LANDING_NECK_NM:
                # the neck closing (no self-contact: past closure the model has no equilibrium),
                # not a fold: tracing it finds no turn, at the price of many held solves
                self.trace_notes.append(
                    f"the neck closes between {self.par} = {prev_v:.8g} and {v:.8g} (neck "
                    + (f"{prev.neck_radius() * self.R0:.3g} nm -> " if prev.neck_radius() is not None else "")
                    + f"{neck * self.R0:.3g} nm): not a fold")
                return step.flagged(StepFlag.CLOSING), d, h
            # a jump, or a fast change on a smooth branch: trace it (the stiffness's sign tells a
            # fold). A first step (nothing predicts it) is traced only if the change persists
            # under bisection. Near the cusp the jump is small and a bisection of it shrinks
            # below 0.3 d0 (C0 0.02 1/nm, Ves 1.6: a ~10 nm^2 bistable range was missed)
            traced = self.traced_step(prev_v, prev, v, step) if self.can_trace() and (
                pred is not None or self.persists(prev_v, prev, v, step.solution)) else None
            if traced is not None:
                if StepFlag.JUMP in traced.flags:
                    return traced, None, None
                return traced, self.jumps.change(prev, traced.solution), traced.value - prev_v
            fold, lo, slo, hi, shi = self.locate_fold(prev_v, prev, v, step.solution)
            if fold:
                self.add_fold(self.records.bracketed(lo, slo, hi, shi))
                step.flags = (StepFlag.JUMP,)
        return step, d, h

    def neck_rule(self, step: Step, prev_v, prev: Optional[Solution]):
        """The neck stop (scan.stop_when.neck_radius_below), landed on its threshold:
        (the Step to record, the Stop or None).

        A traced step that landed on the stop itself is kept; otherwise the crossing is
        located between the last point before this one (the sub-step before it, if the stop
        came on a sub-step) and this one, never across a jump."""
        if StepFlag.STOP in step.flags:
            on = " (on the branch the snapthrough lands on)" if StepFlag.JUMP in step.flags else ""
            return step, Stop(StopReason.NECK, f"neck radius below {self.neck_stop:g} nm at {self.par} = "
                                               f"{step.value:.6g}{on}")
        if not self.past_neck_stop(step.solution):
            return step, None
        lower = step.reached if step.reached is not None else Reached(prev_v, prev)
        if lower.solution is not None and StepFlag.JUMP not in step.flags:   # land on the stop value itself
            upper = step.solution
            secs = upper.seconds
            ctl = self.error_control
            before = None               # the refinement's Outcome (why the re-landed row misses)
            for attempt in range(2):
                lower = Reached(lower.value, self.on_this_mesh(lower.value, lower.solution, upper))
                vs, ss = self.neck.landing(self.solve_at, self.advance, lower.value, lower.solution, step.value, upper)
                secs += ss.seconds
                landed = Step(vs, self.scene_at(vs), replace(ss, seconds=secs), step.substeps, step.halvings,
                              flags=step.flags + (StepFlag.STOP,))
                # under the error control the landed row meets the tolerance too: where it does
                # not, the mesh is refined where its error is and the stop landed on there again
                if not (ctl.adaptive and self.record_estimates and ss.converged):
                    break
                est = landed.estimate = self.estimate_of(ss)
                if np.isfinite(est.worst) and est.worst <= ctl.tol:
                    break
                if attempt == 1:     # landed again on the refined mesh: why it misses, with its estimate
                    landed.control_note = ctl.why_not(Outcome(ss, est, rounds=before.rounds, stalled=before.stalled))
                    break
                out = before = ctl.improve(landed.scene, ss, est, self.solve_on, self.estimate_of)
                landed.control_note = out.note
                if not out.changed:
                    break
                self.on_mesh(out.solution)
                moved = self.on_this_mesh(step.value, upper, out.solution)
                if moved is upper or not self.past_neck_stop(moved):
                    break
                upper = moved
            step = landed
        else:
            step.flagged(StepFlag.STOP)
        return step, Stop(StopReason.NECK, f"neck radius below {self.neck_stop:g} nm at {self.par} = {step.value:.6g}")

    def point_at(self, x: float, a, b):
        """The free solution at x between a and b (warm-started from the nearer one)."""
        near = a if abs(x - a.value) <= abs(x - b.value) else b
        s = self.solve_at(x, near.solution)
        return free_point(x, s) if s.converged else None

    def emit(self, step: Step, state: dict) -> None:
        """Record a step with what traced steps did on the way (events) and the barriers."""
        notes, self.trace_notes = self.trace_notes, []
        for text in notes:
            self.event(text)
        if self.barriers:
            self.annotate(barriers=self.barriers, equal_energy_value=self.equal_energy)
        super().emit(step, state)

    def restore(self, records: list) -> LoopState:
        """The loop state after the last recorded step, and the steps so far.

        The warm start is the recorded Solution itself (every field, bit for bit), so
        the resumed run takes exactly the steps the uninterrupted one would have.
        """
        self.steps = self.restored_steps(records)
        st = LoopState(**records[-1]["state"])
        self._prev = None if st.prev_k is None else self.steps[st.prev_k].solution
        if self._prev is not None:           # the mesh the error control was at
            self.on_mesh(self._prev)
        self.stop = stop_of(st)
        self.barriers, self.equal_energy = list(st.barriers or []), st.equal_energy
        return st


def stop_of(st: LoopState) -> Optional[Stop]:
    """The Stop a loop state records (None: not stopped)."""
    return Stop(StopReason(st.stop_reason), st.stopped_by) if st.stop_reason else None
