"""Natural-parameter continuation over any numeric config key.

Each step re-solves the same NLP warm-started from the previous solution. A step
that fails is retried in halved sub-steps. A step whose result jumps (the tip
curvature or height changes much more than the previous step predicts) is tested
for a fold by bisection: on a smooth branch the change shrinks with the step, at
a fold (the branch ends and the solver lands on another one) it does not. Folds
are recorded, never silently joined.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import numpy as np

from .nlp import Solution
from .outputs import RunWriter, profile_arrays, solution_row
from .scene import Scene, scan_values
from .solver import SceneSolver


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
        s = long.solve(sc, sol_last)
        if s.converged:
            return s
        # a kick: more spontaneous curvature closes the bud, then relax C0 back
        c0 = sc.get("coat.spontaneous_curvature")
        warm = sol_last
        for f in (1.3, 1.15, 1.05, 1.0):
            s = long.solve(sc.with_value("coat.spontaneous_curvature", c0 * f), warm)
            if not s.converged:
                break
            warm = s
        else:
            return s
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
    def run(self):
        values = scan_values(self.scene) if self.par is not None else np.array([np.nan])
        bar = None
        if self.progress:
            try:
                from tqdm import tqdm
                bar = tqdm(total=len(values), delay=2.0, disable=None, unit="step", dynamic_ncols=True,
                           desc=self.scene.get("name")[:30])
            except ImportError:  # progress is a nicety, never a failure
                bar = None
        prev_v, prev = None, None
        prev_d = prev_h = None
        fails = 0
        try:
            for k, v in enumerate(values):
                v = None if np.isnan(v) else float(v)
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
                if sol.converged:
                    fails = 0
                    neck = sol.neck_radius()
                    R0 = self.scene.dimensionless().R0
                    if self.neck_stop is not None and neck is not None and neck * R0 < self.neck_stop:
                        if prev is not None:   # land on the stop value itself
                            vs, ss = self.refine_neck(prev_v, prev, v, sol, self.neck_stop / R0)
                            step = Step(vs, self.scene_at(vs), replace(ss, seconds=sol.seconds + ss.seconds),
                                        flag=(step.flag + " stop").strip())
                        self.emit(k, step)
                        self.stopped_by = (f"neck radius below {self.neck_stop:g} nm "
                                           f"at {self.par} = {step.value:.6g}")
                        break
                else:
                    fails += 1
                self.emit(k, step)
                if bar is not None:
                    bar.update(1)
                    if sol.converged and v is not None:
                        bar.set_postfix_str(f"{self.par}={v:.5g} H0={sol.tip_curvature / R0:.4g}/nm")
                if sol.converged:
                    prev_v, prev = v, sol
                elif fails >= 3:
                    self.stopped_by = f"3 consecutive failed steps (last at {self.par} = {v:.6g})"
                    break
        finally:
            if bar is not None:
                bar.close()
        return self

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
        self.folds.append(fold)
        if self.writer is not None:
            self.writer.folds.append(fold)
            self.writer.events.append(f"fold: {self.par} in [{lo:.6g}, {hi:.6g}]")

    def emit(self, k: int, step: Step) -> None:
        self.steps.append(step)
        if self.on_step is not None:
            self.on_step(step)
        if self.writer is None:
            return
        sol = step.solution
        row = solution_row(step.scene, sol, k, step.value, step.flag)
        prof = profile_arrays(step.scene, sol) if sol.converged else None
        meta = {"step": k, "scan_value": step.value, "status": sol.status, "ipopt_status": sol.ipopt_status,
                "message": sol.message, "iterations": sol.iterations, "seconds": sol.seconds,
                "kkt_residual": sol.kkt_residual, "substeps": step.substeps, "halvings": step.halvings,
                "flag": step.flag}
        ck = None
        if sol.converged:
            ck = {"w": sol.w, "lam_g": sol.lam_g, "lam_x": sol.lam_x, "alpha_nodes": sol.alpha_nodes,
                  "scan_value": np.nan if step.value is None else step.value}
        self.writer.add(row, prof, meta, ck)
