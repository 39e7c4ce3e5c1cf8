"""Natural-parameter continuation over any numeric config key (scan.method: continuation).

Each step re-solves the same NLP warm-started from the previous solution. A step
that fails is retried in halved sub-steps. A step whose result jumps (the tip
curvature or height changes much more than the previous step predicts) is tested
for a fold by bisection: on a smooth branch the change shrinks with the step, at
a fold (the branch ends and the solver lands on another one) it does not. Folds
are recorded, never silently joined.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Optional

import numpy as np

from .driver import Driver, Step
from .scene_solver import SceneSolver
from ..model import energy
from ..model.scene import scan_values
from ..result import Fold
from ..transcription.solution import Solution


def _obs(sol: Solution) -> np.ndarray:
    return np.array([sol.tip_curvature, sol.tip_height])


def distance(a: Solution, b: Solution, c0: float) -> float:
    """Relative change of tip curvature and tip height between two solutions."""
    oa, ob = _obs(a), _obs(b)
    floors = np.array([max(abs(c0), 1e-3) * 0.05, 0.05])  # 5% of C0, 1 nm (in R0 units)
    return float(np.max(np.abs(oa - ob) / (np.abs(oa) + np.abs(ob) + floors)))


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
    done: bool = False


class Continuation(Driver):
    """Natural-parameter continuation of the scene's scan (a single solve without a scan)."""

    method = "continuation"

    def __init__(self, scene, writer=None, progress: bool = True, on_step=None):
        super().__init__(scene, writer, progress, on_step)
        self._prev: Optional[Solution] = None    # the warm start: the last converged solution
        self.solver = SceneSolver(scene)
        self.max_halvings = scene.get("solver.max_halvings")
        self.jump_threshold = scene.get("solver.jump_threshold")
        self.neck_stop = scene.get("scan.stop_when.neck_radius_below")

    # ------------------------------------------------------------------
    def solve_at(self, value, warm: Optional[Solution]) -> Solution:
        self.check_interrupt()
        return self.solver.solve(self.scene_at(value), warm)

    def advance(self, v0, sol0: Optional[Solution], v1) -> Step:
        """From a converged (v0, sol0) to v1, halving the step on failure."""
        if sol0 is None:
            sol = self.solve_at(v1, None)
            return Step(v1, self.scene_at(v1), sol)
        cur_v, cur = v0, sol0
        h = v1 - v0
        halvings = substeps = 0
        secs = 0.0
        iters = 0
        while True:
            trial = v1 if abs((v1 - cur_v)) <= abs(h) * (1 + 1e-12) else cur_v + h
            s = self.solve_at(trial, cur)
            substeps += 1
            secs += s.seconds
            iters += max(s.iterations, 0)
            if s.converged:
                cur_v, cur = trial, s
                if trial == v1:
                    return Step(v1, self.scene_at(v1), replace(cur, seconds=secs, iterations=iters),
                                substeps, halvings)
            else:
                halvings += 1
                h /= 2
                if halvings > self.max_halvings:
                    msg = (f"{s.message} (after {halvings - 1} step halvings from "
                           f"{self.par} = {cur_v:.6g}; raise solver.max_halvings or use more scan.steps)")
                    st = Step(v1, self.scene_at(v1), replace(s, seconds=secs, iterations=iters, message=msg),
                              substeps, halvings)
                    st.reached = (cur_v, cur)
                    return st

    def jump(self, v_last, sol_last: Solution, v1) -> Optional[Solution]:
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

    def locate_fold(self, lo, sol_lo: Solution, hi, sol_hi: Solution, max_bisect: int = 16):
        """Bisect [lo, hi]; return (is_fold, lo, sol_lo, hi, sol_hi)."""
        d0 = distance(sol_lo, sol_hi, self.c0)
        tol = abs(hi - lo) * 2.0 ** -max_bisect
        while abs(hi - lo) > tol:
            mid = 0.5 * (lo + hi)
            s = self.solve_at(mid, sol_lo)
            if not s.converged:
                break
            if distance(sol_lo, s, self.c0) < 0.5 * d0:
                lo, sol_lo = mid, s
            else:
                hi, sol_hi = mid, s
        d_end = distance(sol_lo, sol_hi, self.c0)
        return d_end > 0.5 * d0, lo, sol_lo, hi, sol_hi

    def refine_neck(self, v0, sol0, v1, sol1, target, n_bisect=12):
        """Find where the neck radius crosses `target` (dimensionless) by bisection."""
        def neck(s):
            n = s.neck_radius()
            return np.inf if n is None else n
        lo, slo, hi, shi = v0, sol0, v1, sol1
        for _ in range(n_bisect):
            mid = 0.5 * (lo + hi)
            s = self.solve_at(mid, slo)
            if not s.converged:
                break
            if neck(s) >= target:
                lo, slo = mid, s
            else:
                hi, shi = mid, s
        return hi, shi

    # ------------------------------------------------------------------
    def values(self) -> np.ndarray:
        return scan_values(self.scene) if self.par is not None else np.array([np.nan])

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
            self.stopped_by = st.stopped_by
            self.emit(step, asdict(st))
            sol = step.solution
            self.bar.update(f"{self.par}={v:.5g} H0={sol.tip_curvature / self.R0:.4g}/nm"
                            if sol.converged and v is not None else "")

    def take_step(self, k: int, v, st: LoopState, last: bool):
        """Step k of the scan from loop state `st`: the Step to record and the next state."""
        prev_v, prev, prev_k = st.prev_v, self._prev, st.prev_k
        step = self.advance(prev_v, prev, v)
        prev_d, prev_h = st.prev_d, st.prev_h
        if not step.solution.converged and prev is not None and step.halvings > self.max_halvings:
            step, jumped = self.jump_past_fold(step, v)
            if jumped:
                prev_d = prev_h = None
        sol = step.solution
        if sol.converged and prev is not None and step.flag != "jump":
            prev_d, prev_h = self.jump_test(step, prev_v, prev, v, prev_d, prev_h)
        stopped_by, fails = "", st.fails
        if sol.converged:
            fails = 0
            step, stopped_by = self.neck_rule(step, prev_v, prev, v)
            if not stopped_by:
                prev_k, prev_v, prev = k, v, sol
        else:
            fails += 1
            if fails >= 3:
                stopped_by = f"3 consecutive failed steps (last at {self.par} = {v:.6g})"
        self._prev = prev
        nxt = LoopState(next_k=k + 1, prev_k=prev_k, prev_v=prev_v, prev_d=prev_d, prev_h=prev_h,
                        fails=fails, stopped_by=stopped_by, done=bool(stopped_by) or last)
        return step, nxt

    def jump_past_fold(self, step: Step, v):
        """The step could not be completed even in tiny sub-steps: the branch ends (a fold)
        between the last reachable value and v. (the Step to record, whether it jumped)"""
        reached = step.reached
        other = self.jump(*reached, v)
        if other is None:
            return step, False
        self.record_fold(reached[0], reached[1], v, other,
                         note="continuation could not pass this value: the branch "
                              "ends at a fold; the solver jumped to another branch")
        return Step(v, self.scene_at(v), replace(other, seconds=step.solution.seconds + other.seconds),
                    step.substeps + 1, step.halvings, flag="jump"), True

    def jump_test(self, step: Step, prev_v, prev: Solution, v, prev_d, prev_h):
        """A change much larger than the last step predicts is bisected for a fold (flagged
        'jump'). Returns the (change, step size) that predict the next change."""
        d = distance(prev, step.solution, self.c0)
        h = (v - prev_v) if v is not None else 0.0
        pred = prev_d * abs(h / prev_h) if prev_d is not None and prev_h else None
        if d > self.jump_threshold and (pred is None or d > 3.0 * pred):
            fold, lo, slo, hi, shi = self.locate_fold(prev_v, prev, v, step.solution)
            if fold:
                self.record_fold(lo, slo, hi, shi)
                step.flag = "jump"
        return d, h

    def neck_rule(self, step: Step, prev_v, prev: Optional[Solution], v):
        """The neck stop (scan.stop_when.neck_radius_below), landed on its threshold:
        (the Step to record, why the scan stopped or "")."""
        neck = step.solution.neck_radius()
        if self.neck_stop is None or neck is None or neck * self.R0 >= self.neck_stop:
            return step, ""
        if prev is not None:   # land on the stop value itself
            vs, ss = self.refine_neck(prev_v, prev, v, step.solution, self.neck_stop / self.R0)
            step = Step(vs, self.scene_at(vs), replace(ss, seconds=step.solution.seconds + ss.seconds),
                        flag=(step.flag + " stop").strip())
        return step, f"neck radius below {self.neck_stop:g} nm at {self.par} = {step.value:.6g}"

    def restore(self, records: list) -> LoopState:
        """The loop state after the last recorded step, and the steps so far.

        The warm start is the recorded Solution itself (every field, bit for bit), so
        the resumed run takes exactly the steps the uninterrupted one would have.
        """
        self.steps = self.restored_steps(records)
        st = LoopState(**records[-1]["state"])
        self._prev = None if st.prev_k is None else self.steps[st.prev_k].solution
        self.stopped_by = st.stopped_by
        return st

    def record_fold(self, lo, slo: Solution, hi, shi: Solution, note: str = ""):
        R0, kbt, dim = self.R0, self.scene.kbt, self.scene.dimensionless()
        e = lambda sol: float(energy.to_kBT(sol.energies["total"], dim, kbt))
        self.add_fold(Fold(
            parameter=self.par, kind="bracketed", value=lo,
            tip_curvature_per_nm=slo.tip_curvature / R0, energy_total_kBT=e(slo),
            value_last_on_branch=lo, value_first_after_jump=hi,
            tip_curvature_before_per_nm=slo.tip_curvature / R0,
            tip_curvature_after_per_nm=shi.tip_curvature / R0,
            tip_height_before_nm=slo.tip_height * R0, tip_height_after_nm=shi.tip_height * R0,
            energy_total_before_kBT=e(slo), energy_total_after_kBT=e(shi),
            note=note or ("the branch followed by continuation ends at a fold between these values; "
                          "the solver jumped to another branch")))
