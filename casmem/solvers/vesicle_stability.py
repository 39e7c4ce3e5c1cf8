"""Where an up-down symmetric vesicle loses its stability (SBL's C1^pear), located rather than
bracketed (docs/vesicles.md, "Saddles").

On an up-down symmetric mesh IPOPT continues a symmetric shape (prolate-1) past the point where an
asymmetric mode (the pear's) becomes unstable, and the saddle test (casmem.solvers.vesicle.saddle,
the sign of det K of the KKT matrix K) only says on which side of it a step landed. The point
itself is a root of

    f(t) = sign * min |eig K(t)|,   sign = +1 where det K has a strict minimizer's sign, else -1,

along the branch solved at the scanned value t on fixed nodes (the stable warm start's: a mesh that
moved with t would change the discrete problem, and f with it, by the discretization error). f is
continuous (min |eig| is, and the sign flips only where det K = 0) and, where one eigenvalue of K
passes through zero, linear through it; so Brent's method on f converges like a secant. The
eigenvector of that eigenvalue says which mode it is: up-down antisymmetric at C1^pear (where a
pear branches off), symmetric at a fold of the branch itself (M^pro).
"""
from __future__ import annotations

from dataclasses import dataclass
import time

import numpy as np

from .scene_solver import SceneSolver
from .stability import kkt_det_sign
from .vesicle import SADDLE_MESSAGE
from ..model.scene import Scene
from ..transcription.kkt import kkt_matrix
from ..transcription.nlp import problem_for
from ..transcription.solution import Solution


@dataclass(frozen=True)
class Mode:
    """The KKT matrix's eigenvalue nearest zero at one solution, and its eigenvector's symmetry."""
    eigenvalue: float
    stable: bool            # sign det K is a strict minimizer's, (-1)^m
    antisymmetry: float     # |d_N - d_S| / |d_N + d_S| of the eigenvector's two halves (own frames)

    @property
    def signed(self) -> float:
        """f of the module docstring: |eigenvalue|, negative on the unstable side."""
        return abs(self.eigenvalue) if self.stable else -abs(self.eigenvalue)


def critical_mode(sol: Solution) -> Mode:
    """The eigenvalue of sol's KKT matrix nearest zero (shift-invert Lanczos), whether sol is a
    strict minimizer by det K's sign, and how antisymmetric the eigenvector is. Each half of the
    meridian is transcribed in its own frame from its own pole (casmem.transcription.vesicle), so
    an up-down symmetric perturbation has equal values in the two halves' blocks and an
    antisymmetric one opposite values."""
    import scipy.sparse.linalg as spl
    prob = problem_for(sol.structure)
    K, n = kkt_matrix(prob, sol.w, sol.lam_g, sol.p)
    m = K.shape[0] - n
    s = kkt_det_sign(K)
    ev, vec = spl.eigsh(K, k=1, sigma=0.0, which="LM")
    d = np.zeros(sol.w.size)
    d[prob.lbx != prob.ubx] = vec[:n, 0]
    return Mode(float(ev[0]), s == (-1 if m % 2 else 1), _antisymmetry(prob, d))


def _antisymmetry(prob, d: np.ndarray) -> float:
    """|d_N - d_S| / |d_N + d_S| over the pole heights and the per-interval variables, half N's
    interval i against half S's interval i (both counted from their own pole)."""
    if prob.m != prob.n:            # an odd N: the halves differ by an interval
        return float("nan")
    a, b = _halves(prob)
    return float(np.linalg.norm(d[a] - d[b]) / max(np.linalg.norm(d[a] + d[b]), 1e-300))


def _halves(prob):
    """(a, b): the variable indices of half N and of half S paired entry by entry (the pole
    heights, then interval i of each half, counted from its own pole), as in _antisymmetry."""
    vs, N, d_ = prob.var_slices, prob.structure.intervals, prob.structure.degree
    if prob.m != prob.n:
        raise ValueError("an odd number of intervals: the halves differ by an interval")
    a, b = [np.array([vs["y_pole"].start])], [np.array([vs["y_pole"].start + 1])]
    for key, cols in (("ds", 1), ("x", d_), ("y", d_), ("psi", d_)):
        idx = np.arange(vs[key].start, vs[key].stop).reshape(N, cols, order="F")
        a.append(idx[:prob.m].ravel())
        b.append(idx[prob.m:].ravel())
    return np.concatenate(a), np.concatenate(b)


def softest_modes(sol: Solution, k: int = 3) -> dict:
    """{"symmetric": ..., "antisymmetric": ...}: the k smallest eigenvalues of the reduced Hessian
    Z^T H Z (H the Lagrangian's Hessian, Z an orthonormal basis of the constraints' null space)
    restricted to up-down symmetric (d_N = d_S) and antisymmetric (d_N = -d_S) perturbations of an
    up-down symmetric solution, times the number of intervals (in the raw variables the eigenvalues
    fall like 1/N; N times them converges with the mesh). A negative one is an unstable mode of
    that symmetry; the antisymmetric one passing through zero is a pear's (or a stomatocyte's)
    pitchfork, the symmetric one a fold of the branch itself. Dense: for checks, not for walks."""
    import scipy.linalg as sla
    from ..transcription.kkt import hessian_and_jacobian
    prob = problem_for(sol.structure)
    H, J = hessian_and_jacobian(prob, sol.w, sol.lam_g, sol.p)
    a, b = _halves(prob)
    if np.linalg.norm(sol.w[a] - sol.w[b]) > 1e-6 * np.linalg.norm(sol.w[a] + sol.w[b]):
        raise ValueError("softest_modes needs an up-down symmetric solution (its halves equal in their own frames)")
    free = prob.lbx != prob.ubx
    keep = free[a] & free[b]        # a pair with a fixed member (the matching node's gauge) stays put
    cols = np.arange(a.size)[keep]
    out = {}
    for name, sign in (("symmetric", 1.0), ("antisymmetric", -1.0)):
        B = np.zeros((sol.w.size, cols.size))
        B[a[keep], np.arange(cols.size)] = 1.0 / np.sqrt(2.0)
        B[b[keep], np.arange(cols.size)] = sign / np.sqrt(2.0)
        Z = sla.null_space(J @ B, rcond=1e-10)
        R = Z.T @ (B.T @ H @ B) @ Z
        out[name] = np.linalg.eigvalsh(0.5 * (R + R.T))[:k] * sol.structure.intervals
    return out


@dataclass(frozen=True)
class StabilityLoss:
    """The value of the scanned key where the branch loses its stability, the solution there,
    the bracket it was located in (the last stable step and the first saddle), the mode, and
    what it cost (solves: the walk's and Brent's)."""
    value: float
    solution: Solution
    mode: Mode
    bracket: tuple
    solves: int
    seconds: float


def stability_loss(scene: Scene, key: str, warm: Solution, step: float, limit: float,
                   xtol: float = 1e-6) -> StabilityLoss:
    """Where the branch of `warm` (a stable solution of `scene`, at scene's value of `key`) loses
    its stability, walking from there in steps of `step` (the scene solver's warm steps, each
    re-meshed as in a scan) until a step is a saddle (casmem.solvers.vesicle.saddle), at most to
    `limit`; then Brent's method on f (module docstring) between the last stable step and that
    saddle, every solve on the last stable step's nodes and warm-started from the solution nearest
    in `key`. Raises ValueError if a step fails otherwise, no saddle is met before `limit`, or f
    has no sign change on the bracket."""
    t0 = time.perf_counter()
    solver = SceneSolver(scene)
    if warm.structure != solver.structure:
        raise ValueError("warm was solved on another mesh or model than scene's")
    a, walked = scene.get(key), 0
    while True:
        b = a + step
        if (b - limit) * step > 0:
            raise ValueError(f"stable from {scene.get(key)!r} to {a!r}: no saddle before {key} = {limit!r}")
        sol = solver.solve(scene.with_value(key, b), warm)
        walked += 1
        if not sol.converged:
            if sol.message.startswith(SADDLE_MESSAGE):
                break
            raise ValueError(f"{key} = {b!r}: {sol.message}")
        a, warm = b, sol
    root, sol, mode, solves = _located(solver, scene, key, (a, warm), b, xtol)
    return StabilityLoss(root, sol, mode, (a, b), walked + solves, time.perf_counter() - t0)


def _located(solver, scene: Scene, key: str, stable, unstable_value: float, xtol: float):
    """(the root of f between the stable (value, solution) and unstable_value, the solution
    there, its Mode, the solves): Brent on the stable solution's nodes."""
    from scipy.optimize import brentq
    nodes = stable[1].alpha_nodes
    done = [(*stable, critical_mode(stable[1]))]

    def f(t):
        near = min(done, key=lambda x: abs(x[0] - t))[1]
        p, _ = solver.parameters(scene.with_value(key, t), nodes=nodes)
        sol = solver.ipopt.solve(p, near.w, near.lam_g, near.lam_x)
        if not sol.converged:
            raise ValueError(f"{key} = {t!r}: {sol.message}")
        done.append((t, sol, critical_mode(sol)))
        return done[-1][2].signed

    fa, fb = done[0][2].signed, f(unstable_value)
    if not (fa > 0 > fb):
        raise ValueError(f"no loss of stability between {key} = {stable[0]!r} (f = {fa:.3g}) and "
                         f"{unstable_value!r} (f = {fb:.3g})")
    root = brentq(f, stable[0], unstable_value, xtol=xtol, rtol=4 * np.finfo(float).eps)
    t, sol, mode = min(done, key=lambda x: abs(x[0] - root))
    if t != root:
        f(root)
        t, sol, mode = done[-1]
    return root, sol, mode, len(done) - 1


def as_free(sol: Solution) -> Solution:
    """A vesicle solution held symmetric (vesicle.symmetric) as a point of the free problem: the
    same variables, each constraint group's multipliers copied, the match's x row (absent when
    symmetric) with multiplier zero (its value at a symmetric equilibrium: the row is odd under
    the reflection), the symmetry rows dropped. For the free problem's stability there (its
    inertia, softest_modes: the antisymmetric modes the symmetric problem excludes)."""
    from dataclasses import replace
    st = replace(sol.structure, symmetric=False)
    sym, free = problem_for(sol.structure), problem_for(st)
    lam = np.zeros(free.n_constraints)
    for name, sl in free.constraint_slices.items():
        if name != "match":
            lam[sl] = sol.lam_g[sym.constraint_slices[name]]
    free.copy_match(lam, sym, sol.lam_g)
    return replace(sol, structure=st, lam_g=lam)
