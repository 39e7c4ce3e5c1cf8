"""Closed vesicles in the scene solver: meshes along the meridian, first solves from a start shape,
warm steps by IPOPT (docs/vesicles.md).

`SceneSolver(scene)` is a `VesicleSceneSolver` for a scene with geometry: vesicle, so every scan
method, the held-equilibrium solver and the checks use it unchanged. It differs from the patch's
in what is geometric: the nodes (casmem.transcription.vesicle.vesicle_nodes: equidistributed in
the arc length with weight on the curvature, a node on a coat edge; kept from step to step while
their drift stays within mesh.remesh_drift), the first solve (from vesicle.start_shape, re-meshed
on its own solution until the nodes fit it), and warm starts on new nodes (the vesicle transfer).

Warm steps go to IPOPT: the Newton fast path's condensed, banded form is the patch's (one pole,
one edge); a vesicle's volume and matching rows would border the band (solver.method newton is
accepted and runs IPOPT, and `Solution.solver` says so).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

import numpy as np

from .scene_solver import NECK_CLOSED_NM, SceneSolver, ipopt_for
from ..model.scene import Scene
from ..transcription.mesh import mesh_spec, moved_nodes
from ..transcription.solution import Solution
from ..transcription.vesicle import Meridian, start_shape, vesicle_drift, vesicle_nodes

FIRST_ADAPT_ROUNDS = 3       # a first solve re-meshed on its own solution at most this often
# A solution whose own nodes drift more than this from it (a neck moved within the step: one of
# its intervals then carries several times its share of the monitor) is re-meshed on itself and
# re-solved, up to ADAPT_ROUNDS times: a mesh placed on the previous solution lags a moving neck.
SOLUTION_DRIFT = 0.5
ADAPT_ROUNDS = 2


class VesicleSceneSolver(SceneSolver):
    """SceneSolver for geometry: vesicle (module docstring)."""

    @property
    def newton(self):
        return None

    def fast(self, warm) -> bool:
        return False

    def fast_possible(self, warm) -> bool:      # IPOPT only: no Newton path, on any mesh
        return False

    def load_stiffness(self, sol: Solution) -> Optional[float]:
        return None

    # --- meshes ------------------------------------------------------------------------
    def start_nodes(self, scene: Scene):
        """(the start shape's meridian, nodes on it)."""
        dim = scene.dimensionless()
        mer = start_shape(scene.get("vesicle.start_shape"), scene.get("vesicle.reduced_volume"))
        return mer, self._nodes(scene, mer)

    def _nodes(self, scene: Scene, mer: Meridian) -> np.ndarray:
        dim, spec = scene.dimensionless(), mesh_spec(scene)
        return vesicle_nodes(mer, self.structure.intervals, dim.alpha_max, dim.alpha0, dim.gamma,
                             spec.edge_cluster)

    def nodes_for(self, scene: Scene, warm: Solution, keep: bool = False):
        """(nodes, how): warm's ("keep", moved with a coat edge) while their drift on warm stays
        within mesh.remesh_drift, else adapted to warm ("remesh"); mesh.adapt false: the start
        shape's ("flat"). (`keep`, the patch's held secant's, is not used: IPOPT re-meshes.)"""
        dim, spec, st = scene.dimensionless(), mesh_spec(scene), self.structure
        if not spec.adapt:
            return self.start_nodes(scene)[1], "flat"
        nodes = warm.alpha_nodes
        if (spec.remesh_drift > 0 and nodes.size == st.intervals + 1 and warm.degree == st.degree
                and abs(nodes[-1] - dim.alpha_max) <= 1e-14 * dim.alpha_max
                and vesicle_drift(warm) <= spec.remesh_drift):
            a_old = self.problem.value(warm.p, "alpha0")
            try:
                return moved_nodes(nodes, a_old, dim.alpha0, dim.gamma) if 0 < dim.alpha0 else nodes, "keep"
            except ValueError:
                pass
        return self.adapted(scene, warm)

    def adapted(self, scene: Scene, warm: Solution):
        try:
            return self._nodes(scene, Meridian.of(warm)), "remesh"
        except ValueError:
            return self.start_nodes(scene)[1], "flat"

    def parameters(self, scene: Scene, load_target: Optional[float] = None, warm: Optional[Solution] = None,
                   nodes: Optional[np.ndarray] = None, lam_edge: Optional[float] = None):
        if nodes is None:
            nodes = self.adapted(scene, warm)[0] if warm is not None and mesh_spec(scene).adapt \
                else self.start_nodes(scene)[1]
        if self.structure.load is not None and load_target is None:
            load_target = scene.load_target_dimensionless(scene.get("load.value"))
        return self.problem.parameter_vector(scene.dimensionless(), nodes, load_target or 0.0), nodes

    # --- solves --------------------------------------------------------------------------
    def solve(self, scene: Scene, warm: Optional[Solution] = None, load_target: Optional[float] = None,
              keep: bool = False) -> Solution:
        """One vesicle, warm-started from `warm` if given. A load (load.type pole_distance) holds
        its displacement (load.value, nm): the first solve is the free vesicle, then held there
        and moved to the target. (`keep` is the patch solver's; a vesicle fits its own mesh.)"""
        if self.structure.load is None or load_target is not None:
            return self._solve(scene, warm, load_target)
        if warm is None or not warm.converged or warm.load_displacement is None:
            warm = self.free_start(scene)
            if not warm.converged:
                return warm
        return self._solve(scene, warm, None)

    def _solve(self, scene: Scene, warm: Optional[Solution], load_target: Optional[float]) -> Solution:
        sol = self._solve_raw(scene, warm, load_target)
        if warm is not None and sol.converged:
            sol = self.fit(scene, sol, SOLUTION_DRIFT, ADAPT_ROUNDS)
        return vesicle_checked(scene, sol)

    def solve_on(self, scene: Scene, warm: Solution, nodes: Optional[np.ndarray] = None,
                 load_target: Optional[float] = None) -> Solution:
        """The scene on `nodes` (None: this size's nodes fitted to warm) from a converged `warm` of
        any mesh size (the error control's re-solve): IPOPT from the vesicle transfer; with a
        load at `load_target` (None: the scene's load.value). Marked remeshed."""
        if nodes is None:
            nodes = self.adapted(scene, warm)[0]
        p, _ = self.parameters(scene, load_target, warm, nodes=nodes)
        self.stats["ipopt"] += 1
        sol = replace(self.ipopt.solve(p, *self.problem.transfer(warm, nodes)), remeshed=True)
        return vesicle_checked(scene, sol)

    def fit(self, scene: Scene, sol: Solution, tol: float, rounds: int) -> Solution:
        """sol re-meshed on itself and re-solved (warm, from the transfer) while its nodes drift
        more than tol from it, at most `rounds` times; the seconds and iterations add up."""
        spec = mesh_spec(scene)
        for _ in range(rounds):
            if not spec.adapt or vesicle_drift(sol) <= tol:
                break
            nodes = self._nodes(scene, Meridian.of(sol))
            # (the node parameters made for the new nodes: the coat edge's selector moves with them)
            p = self.problem.parameter_vector_from(self.problem, sol.p, nodes)
            self.stats["ipopt"] += 1
            nxt = self.ipopt.solve(p, *self.problem.transfer(sol, nodes))
            if not nxt.converged:
                break
            sol = replace(nxt, seconds=sol.seconds + nxt.seconds, iterations=sol.iterations + nxt.iterations,
                          remeshed=True)
        return sol

    def _ipopt_warm(self, p, warm: Solution, nodes, how: str) -> Solution:
        self.stats["ipopt"] += 1
        if how == "keep" and warm.structure == self.structure:
            return self.ipopt.solve(p, warm.w, warm.lam_g, warm.lam_x)
        return self.ipopt.solve(p, *self.problem.transfer(warm, nodes))

    def first_solve(self, scene: Scene, p, nodes) -> Solution:
        """From the start shape (vesicle.start_shape) on `nodes` (warm-start barrier, then the
        cold one), then re-meshed on its own solution and re-solved while the nodes drift more
        than mesh.remesh_drift from it (up to FIRST_ADAPT_ROUNDS times)."""
        mer, _ = self.start_nodes(scene)
        start = self.problem.start(mer, nodes)
        sol = self.ipopt.solve(p, *start)
        if not sol.converged:
            cold = self.ipopt.solve(p, *start, cold=True)
            cold = replace(cold, seconds=sol.seconds + cold.seconds,
                           iterations=max(sol.iterations, 0) + max(cold.iterations, 0))
            if not cold.converged:
                return replace(cold, message=f"no solution from the {scene.get('vesicle.start_shape')} start shape "
                                             f"(IPOPT: {cold.message}): try another vesicle.start_shape, more "
                                             f"mesh.intervals, or reach this scene by a scan from one that solves")
            sol = cold
        return self.fit(scene, sol, max(mesh_spec(scene).remesh_drift, 0.15), FIRST_ADAPT_ROUNDS)


SADDLE_MESSAGE = "an unstable equilibrium"     # how vesicle_checked's message for a saddle begins


def saddle(sol: Solution) -> bool:
    """Is sol an unstable equilibrium of its NLP: sign(det K) of its KKT matrix is not that of a
    strict minimizer, (-1)^m (casmem.solvers.stability.kkt_det_sign: an odd number of unstable
    modes)? The discretization is up-down symmetric on a symmetric mesh, so IPOPT continues an
    up-down symmetric shape past the point where it loses its stability (where a pear or a
    stomatocyte branches off, SBL's C1^pear): its iterates never leave the symmetric subspace,
    whose gradient has no asymmetric component. (The patch's Newton path has the same guard.)"""
    from ..transcription.kkt import kkt_matrix
    from .stability import kkt_det_sign
    K, n = kkt_matrix(problem_for_sol(sol), sol.w, sol.lam_g, sol.p)
    s = kkt_det_sign(K)
    return s != 0 and s != (-1 if (K.shape[0] - n) % 2 else 1)


def problem_for_sol(sol: Solution):
    from ..transcription.nlp import problem_for
    return problem_for(sol.structure)


def vesicle_checked(scene: Scene, sol: Solution) -> Solution:
    """A converged vesicle whose neck has closed (the meridian touches the axis) is a failure that
    says so: past closure the model (no self-contact) has no equilibrium, only discrete minima
    pinned on the axis. So is a saddle (`saddle`): the branch followed has lost its stability."""
    if not sol.converged:
        return sol
    if saddle(sol):
        return replace(sol, status="failed", message=(
            SADDLE_MESSAGE + " (sign det of the KKT matrix: an odd number of unstable modes): the "
            "branch followed has lost its stability here (an up-down symmetric shape where a pear or a "
            "stomatocyte branches off, or past a fold); start from another vesicle.start_shape, trace "
            "(scan.method: trace), or hold an up-down symmetric branch symmetric (vesicle.symmetric: true)"))
    neck = sol.neck_radius()
    R0 = scene.dimensionless().R0
    if neck is None or neck * R0 >= NECK_CLOSED_NM:
        return sol
    return replace(sol, status="failed", message=(
        f"the neck has closed (radius {neck * R0:.2g} nm < {NECK_CLOSED_NM:g} nm, the meridian touches the "
        f"axis): a budded vesicle beyond its limit shape; stop the scan before it "
        f"(scan.stop_when.neck_radius_below)"))


def refined_nodes(sol: Solution) -> np.ndarray:
    """sol's nodes with every interval split at its arc-length midpoint (2N + 1)."""
    mer = Meridian.of(sol)
    s = mer.s_at(sol.alpha_nodes)
    mid = mer.alpha_at(0.5 * (s[1:] + s[:-1]), sol.alpha_nodes[-1])
    out = np.empty(2 * sol.alpha_nodes.size - 1)
    out[0::2], out[1::2] = sol.alpha_nodes, mid
    if np.any(np.diff(out) <= 0):
        out[1::2] = 0.5 * (sol.alpha_nodes[1:] + sol.alpha_nodes[:-1])
    return out


def refined_solution(sol: Solution, ipopt_options: Optional[dict] = None) -> Optional[Solution]:
    """sol's vesicle re-solved on every interval halved (IPOPT from the transfer), or None if it
    fails (casmem.solvers.accuracy.vesicle_estimate)."""
    from ..transcription.nlp import problem_for
    st = sol.structure
    st2 = replace(st, intervals=2 * st.intervals)
    prob, prob2 = problem_for(st), problem_for(st2)
    nodes2 = refined_nodes(sol)
    p2 = prob2.parameter_vector_from(prob, sol.p, nodes2)
    fine = ipopt_for(st2, dict(ipopt_options or {})).solve(p2, *prob2.transfer(sol, nodes2))
    return fine if fine.converged else None
