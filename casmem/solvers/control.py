"""Error control: `solver.accuracy` is a tolerance that every row meets.

After a step, the error of every output is estimated (casmem.solvers.accuracy). Where the
largest estimate is above MARGIN x tolerance the mesh is re-placed **where the error is** and
the step solved again on it, up to MAX_ROUNDS times, aiming at TARGET x tolerance (room for the
error to grow along the scan before the next re-placement); where it has been below COARSEN x
tolerance at two estimates in a row the mesh may coarsen (kept only if it stays below MARGIN x
tolerance). Between re-placements the nodes are kept, moving with the coat edge (casmem.
solvers.scene_solver.SceneSolver.nodes_for with keep_nodes), so the Newton path's predictor
covers the steps.

Where the error is: the refined solve of the estimate gives, per interval, the local
interpolation error eta_k of the angle psi (accuracy.Estimate.indicator). A new mesh
equidistributes the density m_k = (eta_k / mean eta)^(BETA / (d + 1)) / h_k (h_k the interval's
arc length) in the arc length of the solution: with BETA = 1 that equidistributes eta itself
(which grows like h^(d+1)), with BETA = 0.5 (measured the better one, below) half-way from the
current mesh. Measured at a fixed size on twelve scenes (0.002-1 pN/nm, 400-1,600 nm patches,
30 and 60 intervals x 4, each from the arc-length monitor's mesh of casmem.transcription.mesh):
the worst output error fell 1.5x to 60x (BETA = 1: 0.8x to 25x).

Sizes: a new size is a new NLP and new Newton blocks (about 0.1 s to build, once per process),
so the intervals move along casmem.transcription.mesh.SIZES: a breach first re-places the nodes
at the same size (kept nodes that a closing neck has outrun are the usual cause, and no new NLP
is built), and in later rounds jumps to the size the estimate's order predicts,
N (est / (TARGET tol))^(1/(d + 1)) (d the degree), up to mesh.MAX_INTERVALS. Measured on the
low-tension scene to the neck stop at 1e-4: re-placed at 24 intervals, estimates of 1e-4 to
2e-4 fell to 8e-6; by the prediction (the rule before: the first breach re-placed only within
4x of the target, which a breach never is) 9.8e-4 at 40 intervals went to 120 and 2.5e-8, 400x
below the aim, and coarsened back two steps later: 14 size changes over 8 sizes before, 3 over
4 after.

Modes (`ErrorControl`): the tolerance controls the mesh when solver.accuracy is set and
mesh.intervals is null (the default); an explicit mesh.intervals is a fixed mesh (every row
estimated, and flagged if it misses the tolerance); solver.accuracy null: estimates only.

A closed vesicle (geometry: vesicle) is under the same tolerance: its estimate is the step
re-solved on every interval halved (accuracy.vesicle_estimate, IPOPT), which has no per-interval
indicator, so a breach moves straight to the size the order predicts, on nodes fitted to the
solution (casmem.solvers.vesicle); its traced points are estimated but not refined, and its folds
carry no estimate (accuracy.fold_estimate is the patch's).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .accuracy import Estimate
from ..model.physics import R0_NM
from ..transcription import mesh as meshmod
from ..transcription.solution import Solution

MARGIN = 0.5      # a row above MARGIN x tolerance re-places the mesh
TARGET = 0.1      # a re-placed mesh aims at TARGET x tolerance
COARSEN = 0.01    # two estimates in a row below COARSEN x tolerance: try a coarser mesh
MAX_ROUNDS = 4    # re-solves of one step
BETA = 0.5
STALL = 0.5       # a larger mesh that reduces the estimate less than this factor ends the rounds


@dataclass
class Outcome:
    """What the control did at one step: the solution kept, its estimate, and a note."""
    solution: Solution
    estimate: Estimate
    rounds: int = 0
    changed: bool = False          # the mesh changed (size or nodes)
    note: str = ""                 # why a tolerance is not met ("" when met, or no tolerance)
    stalled: bool = False          # a finer mesh did not reduce the estimate (round-off)


class ErrorControl:
    """The error control of one walk (module docstring): `scene` is the resolved config's
    scene (mesh keys as given)."""

    def __init__(self, scene):
        self.tol = scene.get("solver.accuracy")
        self.vesicle = bool(scene.vesicle)         # estimates without an indicator (module docstring)
        self.every = scene.get("solver.error_every")
        self.adaptive = self.tol is not None and scene.get("mesh.intervals") is None and self.every > 0
        self.intervals, self.degree = meshmod.mesh_of(scene)
        self.start_intervals = self.intervals      # the starting mesh (a continuation traces its jumps on it)

    @property
    def estimating(self) -> bool:
        return self.every > 0

    def working(self, scene):
        """The scene on the mesh the control is at (mesh.intervals, mesh.degree filled in)."""
        cfg = dict(scene.cfg, mesh=dict(scene.cfg["mesh"], intervals=int(self.intervals), degree=int(self.degree)))
        return type(scene)(cfg)

    def met(self, est: Estimate) -> bool:
        w = est.worst
        return self.tol is None or (math.isfinite(w) and w <= self.tol)

    # --- the next mesh ---------------------------------------------------------------------
    def predicted_size(self, n: int, worst: float, aim: float) -> float:
        """The intervals the estimate's order predicts for `aim`: N (worst / aim)^(1/(d + 1)) (the
        orders measured at degree 4 were 4.5 to 6.6; a first guess that falls short costs one
        more round, one that overshoots a mesh too fine until it coarsens)."""
        return n * (worst / aim) ** (1.0 / (self.degree + 1))

    def nodes(self, scene, sol: Solution, est: Estimate, n: int) -> np.ndarray:
        """n nodes equidistributing the error density of est on sol (module docstring), a node
        on the coat edge. Raises ValueError if they cannot be placed."""
        from ..transcription import warmstart
        d = sol.degree
        s_nodes = np.concatenate([[0.0], sol.s[d::d]])
        h = np.maximum(np.diff(s_nodes), 1e-300)
        eta = np.maximum(est.indicator, 1e-300)
        dim = scene.dimensionless()
        spec = meshmod.mesh_spec(scene)
        # the error's density eta^(1/(d+1)) / h (its equidistribution) blended geometrically
        # with the arc-length monitor's on this solution: a kept mesh that a closing neck has
        # outrun is not the base the error corrects
        fun = meshmod.arc_monitor(warmstart.s_of_alpha(sol), dim.alpha_max, dim.alpha0, dim.gamma, spec)[0]
        m = meshmod.interval_means(fun, s_nodes)
        log_e = np.log(eta) / (d + 1) - np.log(h)
        log_m = np.log(np.maximum(m, 1e-300))
        log_density = BETA * (log_e - log_e.mean()) + (1.0 - BETA) * (log_m - log_m.mean())
        density = np.exp(log_density)
        edge = meshmod.edge_index(sol.alpha_nodes, dim.alpha0) if 0.0 < dim.alpha0 < dim.alpha_max else None
        return meshmod.equidistributed_nodes(s_nodes, density, n, lambda s: np.interp(s, sol.s, sol.alpha), edge)

    # --- the loop ------------------------------------------------------------------------------
    def improve(self, scene, sol: Solution, est: Estimate, solve_on: Callable, estimate: Callable,
                coarsen: bool = False, scene_of: Optional[Callable] = None) -> Outcome:
        """Re-place the mesh of one step while its estimate is above MARGIN x tolerance (or try
        a coarser one with `coarsen`). scene: the step's scene (any mesh); solve_on(scene, warm,
        nodes) -> Solution and estimate(Solution) -> Estimate. The best solution found is kept
        (the lowest worst estimate); the control then sits at its mesh. scene_of(solution): the
        scene a re-solved solution belongs to when a re-solve moves the scanned value (a traced
        point: F = 0 again at its held displacement moves the coat area, and with it the coat
        edge's node, which the next mesh must keep); default: `scene` for every solution."""
        out = Outcome(sol, est)
        if not self.adaptive or not sol.converged:
            out.note = self.why_not(out)
            return out
        tol = self.tol
        aim = TARGET * tol
        best_sol, best = sol, est
        for r in range(MAX_ROUNDS):
            w = best.worst
            n = best_sol.structure.intervals
            if coarsen and r == 0:
                n_new = meshmod.size_at_most(max(self.predicted_size(n, max(w, 1e-300), aim), meshmod.SIZES[0]))
                if n_new >= n:
                    break
            elif math.isfinite(w) and w <= MARGIN * tol:
                break
            elif not math.isfinite(w):
                n_new = meshmod.size_at_least(n + 1)
            elif r == 0 and best.indicator is not None:
                n_new = n
            else:
                n_new = max(meshmod.size_at_least(self.predicted_size(n, w, aim)), meshmod.size_at_least(n + 1))
            if n_new > meshmod.MAX_INTERVALS or (n_new == n and r > 0) or \
                    (n == meshmod.MAX_INTERVALS and n_new >= n and r > 0):
                break
            at = scene if scene_of is None else scene_of(best_sol)
            try:
                if best.indicator is None:
                    raise ValueError("no indicator")
                nodes = self.nodes(at, best_sol, best, n_new)
            except ValueError:
                nodes = None                # the arc-length monitor's mesh of that size
            sc = at.with_intervals(n_new)
            warm = best.solution if best.solution is not None and nodes is None else best_sol
            new = solve_on(sc, warm, nodes)
            out.rounds += 1
            if not new.converged:
                continue
            e2 = estimate(new)
            if coarsen:
                if math.isfinite(e2.worst) and e2.worst <= MARGIN * tol:
                    best_sol, best = new, e2
                break
            if math.isfinite(e2.worst) and (not math.isfinite(w) or e2.worst < w):
                gain = e2.worst / w if math.isfinite(w) and w > 0 else 0.0
                best_sol, best = new, e2
                if gain > STALL and n_new > n:
                    out.stalled = True          # a finer mesh hardly helps: round-off, not the mesh
                    break
            elif n_new > n:
                out.stalled = True
                break
        if best_sol is not sol:
            out.solution, out.estimate, out.changed = best_sol, best, True
            self.intervals = best_sol.structure.intervals
        out.note = self.why_not(out)
        return out

    def why_not(self, out: Outcome, why: Optional[str] = None) -> str:
        """Why a step's tolerance is not met ("" when it is, or without one); `why`: the reason,
        when the caller knows it (a point the control does not refine)."""
        if self.tol is None or not out.solution.converged or self.met(out.estimate):
            return ""
        w = out.estimate.worst
        what = (f"error estimate {w:.2g} (of {worst_output(out.estimate)}) above solver.accuracy {self.tol:g}"
                if math.isfinite(w) else f"no error estimate (the refined solve failed) for solver.accuracy {self.tol:g}")
        if why is not None:
            pass
        elif not self.adaptive:
            why = ("the mesh is fixed (mesh.intervals is set: remove it to let the error control refine)"
                   if self.every > 0 else "solver.error_every 0: no error control")
        elif out.solution.structure.intervals >= meshmod.MAX_INTERVALS:
            why = f"the mesh is at its largest size ({meshmod.MAX_INTERVALS} intervals)"
        elif out.stalled:
            why = (f"a finer mesh than {out.solution.structure.intervals} intervals does not reduce the estimate "
                   f"(the round-off of the solution; a looser solver.accuracy)")
        else:
            neck = out.solution.neck_radius()
            why = (f"refining {out.rounds} time(s) did not get there" +
                   ("; the neck is closing" if neck is not None and neck * R0_NM < 4.0 else ""))
        return f"{what}: {why}"


def worst_output(est: Estimate) -> str:
    vals = {k: (v if math.isfinite(v) else math.inf) for k, v in est.errors.items()}
    return max(vals, key=vals.get) if vals else ""
