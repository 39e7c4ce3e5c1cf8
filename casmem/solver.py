"""Scene -> NLP parameters -> Solution, with warm starts and a robust first solve."""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

import numpy as np

from .mesh import material_nodes, adapted_nodes
from .nlp import Problem, Solution, Structure
from .physics import area_to_alpha
from .scene import Scene

_PROBLEMS: dict = {}


def problem_for(structure: Structure, ipopt_options: dict) -> Problem:
    """One NLP per structure (and solver options), cached for the process."""
    key = (structure, tuple(sorted(ipopt_options.items())))
    if key not in _PROBLEMS:
        _PROBLEMS[key] = Problem(structure, ipopt_options)
    return _PROBLEMS[key]


class SceneSolver:
    """Solves scenes of one structure; every numeric input is an NLP parameter."""

    def __init__(self, scene: Scene, max_iter: Optional[int] = None):
        self.structure = scene.structure()
        opts = scene.ipopt_options()
        if max_iter is not None:
            opts["max_iter"] = max_iter
        self.problem = problem_for(self.structure, opts)

    def parameters(self, scene: Scene, load_target: Optional[float] = None,
                   warm: Optional[Solution] = None):
        """NLP parameters; the mesh follows the arc length of `warm` if given."""
        dim = scene.dimensionless()
        spec = scene.mesh_spec()
        if warm is not None and spec.adapt:
            nodes = adapted_nodes(self.problem.s_of_alpha(warm), dim.alpha_max, dim.alpha0, dim.gamma, spec)
        else:
            nodes = material_nodes(dim.alpha_max, dim.alpha0, dim.gamma, spec)
        band = (0.0, 0.0)
        if self.structure.load is not None:
            b0, b1 = scene.band
            band = (area_to_alpha(b0), area_to_alpha(b1))
            if load_target is None:
                load_target = scene.load_target_dimensionless(scene.get("load.value"))
        p = self.problem.parameters(dim, nodes, load_target=load_target or 0.0, band=band)
        return p, nodes

    def solve(self, scene: Scene, warm: Optional[Solution] = None,
              load_target: Optional[float] = None) -> Solution:
        """Solve one scene, warm-started from `warm` (primal and dual) if given."""
        if warm is not None and warm.converged:
            p, nodes = self.parameters(scene, load_target, warm)
            if scene.mesh_spec().adapt:
                return self.problem.solve(p, *self.problem.transfer(warm, nodes))
            return self.problem.solve(p, warm.w, warm.lam_g, warm.lam_x)
        p, nodes = self.parameters(scene, load_target)
        return self.first_solve(scene, p, nodes)

    def first_solve(self, scene: Scene, p, nodes) -> Solution:
        """From the flat disk; if that fails, ramp C0 up from zero in a few steps."""
        sol = self.problem.solve(p, self.problem.flat_guess(nodes))
        if sol.converged:
            return sol
        c0 = scene.get("coat.spontaneous_curvature")
        warm = None
        total_secs, total_it = sol.seconds, max(sol.iterations, 0)
        for frac in (0.25, 0.5, 0.75, 1.0):
            sc = scene.with_value("coat.spontaneous_curvature", c0 * frac)
            pp, _ = self.parameters(sc)
            w0 = self.problem.flat_guess(nodes) if warm is None else warm.w
            warm = self.problem.solve(pp, w0, None if warm is None else warm.lam_g,
                                      None if warm is None else warm.lam_x)
            total_secs += warm.seconds
            total_it += max(warm.iterations, 0)
            if not warm.converged:
                return replace(warm, seconds=total_secs,
                               message="no solution from the flat start even with a C0 ramp; "
                                       "try a finer mesh or a smaller first scan value")
        return replace(warm, seconds=total_secs, iterations=total_it)
