"""Natural-parameter continuation over any numeric config key.

Each step re-solves the same NLP warm-started from the previous solution. A step
that fails is retried in halved sub-steps. A step whose result jumps (the tip
curvature or height changes much more than the previous step predicts) is tested
for a fold by bisection: on a smooth branch the change shrinks with the step, at
a fold (the branch ends and the solver lands on another one) it does not. Folds
are recorded, never silently joined.
"""
from __future__ import annotations

import os
import signal
import threading
from dataclasses import asdict, dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from ..transcription.solution import Solution
from ..io.rows import profile_arrays, solution_row
from ..io.rundir import RunWriter
from ..model.scene import Scene, scan_values
from ..solvers.scene_solver import SceneSolver


@dataclass
class Step:
    value: Optional[float]
    scene: Scene
    solution: Solution
    substeps: int = 1
    halvings: int = 0
    flag: str = ""
    reached: Optional[tuple] = None   # (value, solution) last converged on the way, if it failed


def _obs(sol: Solution) -> np.ndarray:
    return np.array([sol.tip_curvature, sol.tip_height])


def distance(a: Solution, b: Solution, c0: float) -> float:
    """Relative change of tip curvature and tip height between two solutions."""
    oa, ob = _obs(a), _obs(b)
    floors = np.array([max(abs(c0), 1e-3) * 0.05, 0.05])  # 5% of C0, 1 nm (in R0 units)
    return float(np.max(np.abs(oa - ob) / (np.abs(oa) + np.abs(ob) + floors)))


@dataclass
class Continuation:
    scene: Scene
    writer: Optional[RunWriter] = None
    progress: bool = True
    on_step: Optional[Callable[[Step], None]] = None
    steps: list = field(default_factory=list)
    folds: list = field(default_factory=list)
    stopped_by: str = ""

    def __post_init__(self):
        self._prev: Optional[Solution] = None    # the warm start: the last converged solution
        self._pending_folds: list = []
        self._interrupts = Interrupts()
        self.solver = SceneSolver(self.scene)
        self.par = self.scene.get("scan.parameter")
        self.c0 = self.scene.dimensionless().c0
        sc = self.scene
        self.max_halvings = sc.get("solver.max_halvings")
        self.jump_threshold = sc.get("solver.jump_threshold")
        self.neck_stop = sc.get("scan.stop_when.neck_radius_below")

    # ------------------------------------------------------------------
    def scene_at(self, value: float) -> Scene:
        return self.scene if self.par is None else self.scene.with_value(self.par, value)

    def solve_at(self, value, warm: Optional[Solution]) -> Solution:
        self._interrupts.check()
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
        self._interrupts.check()
        s = long.solve(sc, sol_last)
        if s.converged:
            return s
        # a kick: more spontaneous curvature closes the bud, then relax C0 back
        c0 = sc.get("coat.spontaneous_curvature")
        warm = sol_last
        for f in (1.3, 1.15, 1.05, 1.0):
            self._interrupts.check()
            s = long.solve(sc.with_value("coat.spontaneous_curvature", c0 * f), warm)
            if not s.converged:
                break
            warm = s
        else:
            return s
        self._interrupts.check()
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

    def run(self):
        """Walk the scan; with a resumed writer, continue from its last finished step."""
        values = self.values()
        records = getattr(self.writer, "records", None) or []
        st = self.restore(records) if records else LoopState()
        bar = None
        if self.progress and not st.done:
            try:
                from tqdm import tqdm
                bar = tqdm(total=len(values), initial=st.next_k, delay=2.0, disable=None, unit="step",
                           dynamic_ncols=True, desc=self.scene.get("name")[:30])
            except ImportError:  # progress is a nicety, never a failure
                bar = None
        try:
            with self._interrupts:
                while not st.done:
                    self._interrupts.check()
                    k = st.next_k
                    v = None if np.isnan(values[k]) else float(values[k])
                    step, st = self.take_step(k, v, st, last=k == len(values) - 1)
                    self.emit(k, step, st)
                    if bar is not None:
                        bar.update(1)
                        sol = step.solution
                        if sol.converged and v is not None:
                            R0 = self.scene.dimensionless().R0
                            bar.set_postfix_str(f"{self.par}={v:.5g} H0={sol.tip_curvature / R0:.4g}/nm")
        finally:
            if bar is not None:
                bar.close()
        return self

    def take_step(self, k: int, v, st: "LoopState", last: bool):
        """Step k of the scan from loop state `st`: the Step to record and the next state."""
        prev_v, prev, prev_d, prev_h, fails = st.prev_v, self._prev, st.prev_d, st.prev_h, st.fails
        prev_k = st.prev_k
        step = self.advance(prev_v, prev, v)
        sol = step.solution
        if not sol.converged and prev is not None and step.halvings > self.max_halvings:
            # the step could not be completed even in tiny sub-steps: the branch
            # ends (a fold) between the last reachable value and v
            reached = step.reached
            other = self.jump(*reached, v)
            if other is not None:
                self.record_fold(reached[0], reached[1], v, other,
                                 note="continuation could not pass this value: the branch "
                                      "ends at a fold; the solver jumped to another branch")
                step = Step(v, self.scene_at(v), replace(other, seconds=sol.seconds + other.seconds),
                            step.substeps + 1, step.halvings, flag="jump")
                sol = step.solution
                prev_d = prev_h = None
        if sol.converged and prev is not None and step.flag != "jump":
            d = distance(prev, sol, self.c0)
            h = (v - prev_v) if v is not None else 0.0
            pred = prev_d * abs(h / prev_h) if prev_d is not None and prev_h else None
            if d > self.jump_threshold and (pred is None or d > 3.0 * pred):
                fold, lo, slo, hi, shi = self.locate_fold(prev_v, prev, v, sol)
                if fold:
                    self.record_fold(lo, slo, hi, shi)
                    step.flag = "jump"
            prev_d, prev_h = d, h
        stopped_by = ""
        if sol.converged:
            fails = 0
            neck = sol.neck_radius()
            R0 = self.scene.dimensionless().R0
            if self.neck_stop is not None and neck is not None and neck * R0 < self.neck_stop:
                if prev is not None:   # land on the stop value itself
                    vs, ss = self.refine_neck(prev_v, prev, v, sol, self.neck_stop / R0)
                    step = Step(vs, self.scene_at(vs), replace(ss, seconds=sol.seconds + ss.seconds),
                                flag=(step.flag + " stop").strip())
                stopped_by = (f"neck radius below {self.neck_stop:g} nm "
                              f"at {self.par} = {step.value:.6g}")
            else:
                prev_k, prev_v, prev = k, v, sol
        else:
            fails += 1
            if fails >= 3:
                stopped_by = f"3 consecutive failed steps (last at {self.par} = {v:.6g})"
        self._prev = prev
        nxt = LoopState(next_k=k + 1, prev_k=prev_k, prev_v=prev_v, prev_d=prev_d, prev_h=prev_h,
                        fails=fails, stopped_by=stopped_by, done=bool(stopped_by) or last)
        return step, nxt

    def restore(self, records: list) -> "LoopState":
        """The loop state after the last recorded step, and the steps so far.

        The warm start is the recorded Solution itself (every field, bit for bit), so
        the resumed run takes exactly the steps the uninterrupted one would have.
        """
        for rec in records:
            m = rec["meta"]
            v = m["scan_value"]
            self.steps.append(Step(v, self.scene_at(v) if v is not None else self.scene, rec["solution"],
                                   m.get("substeps", 1), m.get("halvings", 0), m.get("flag", "")))
        st = LoopState(**records[-1]["state"])
        self._prev = None if st.prev_k is None else self.steps[st.prev_k].solution
        self.folds = list(self.writer.folds)
        self.stopped_by = st.stopped_by
        return st

    def record_fold(self, lo, slo: Solution, hi, shi: Solution, note: str = ""):
        R0 = self.scene.dimensionless().R0
        e_unit = self.scene.dimensionless().energy_unit_pN_nm / self.scene.kbt
        fold = {
            "parameter": self.par,
            "value_last_on_branch": lo, "value_first_after_jump": hi,
            "tip_curvature_before_per_nm": slo.tip_curvature / R0,
            "tip_curvature_after_per_nm": shi.tip_curvature / R0,
            "tip_height_before_nm": slo.tip_height * R0, "tip_height_after_nm": shi.tip_height * R0,
            "energy_total_before_kBT": slo.energies["total"] * e_unit,
            "energy_total_after_kBT": shi.energies["total"] * e_unit,
            "note": note or ("the branch followed by continuation ends at a fold between these values; "
                             "the solver jumped to another branch"),
        }
        # kept aside until the step is recorded: an interrupted step leaves no trace
        self._pending_folds.append(fold)

    def emit(self, k: int, step: Step, state: "LoopState") -> None:
        folds, self._pending_folds = self._pending_folds, []
        self.folds.extend(folds)
        self.steps.append(step)
        self.stopped_by = state.stopped_by
        if self.writer is not None:
            for f in folds:
                self.writer.folds.append(f)
                self.writer.events.append(f"fold: {self.par} in [{f['value_last_on_branch']:.6g}, "
                                          f"{f['value_first_after_jump']:.6g}]")
            sol = step.solution
            row = solution_row(step.scene, sol, k, step.value, step.flag)
            prof = profile_arrays(step.scene, sol) if sol.converged else None
            meta = {"step": k, "scan_value": step.value, "status": sol.status, "ipopt_status": sol.ipopt_status,
                    "message": sol.message, "iterations": sol.iterations, "seconds": sol.seconds,
                    "kkt_residual": sol.kkt_residual, "substeps": step.substeps, "halvings": step.halvings,
                    "flag": step.flag}
            self.writer.add(row, prof, meta, solution=sol, state=asdict(state))
        if self.on_step is not None:
            self.on_step(step)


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


class Interrupts:
    """SIGINT/SIGTERM become a flag that the scan checks between solves.

    CasADi catches a KeyboardInterrupt raised inside IPOPT's callbacks, warns and
    lets IPOPT go on (the interrupted evaluation counts as failed, so the step may
    even take a different path): Ctrl-C would often be lost. With a flag nothing is
    raised inside IPOPT; the scan raises KeyboardInterrupt itself before the next
    solve, between whole steps' records. A second signal exits at once (every file
    is written by atomic rename, so that is safe too).
    """

    SIGNALS = ("SIGINT", "SIGTERM")

    def __init__(self):
        self.caught = None
        self._old = {}

    def __enter__(self):
        self.caught = None
        if threading.current_thread() is threading.main_thread():
            for name in self.SIGNALS:
                sig = getattr(signal, name)
                try:
                    self._old[sig] = signal.signal(sig, self._handler)
                except (ValueError, OSError):   # not settable here: keep the default
                    pass
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}
        return False

    def _handler(self, signum, frame):
        if self.caught is not None:       # the second one: stop now
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.caught = signum
        os.write(2, b"\ncasmem: stopping after the current solve (interrupt again to stop at once)\n")

    def check(self):
        if self.caught is not None:
            raise KeyboardInterrupt(signal.Signals(self.caught).name)
