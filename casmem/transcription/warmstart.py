"""Start points for the NLP: the flat disk, and a previous solution moved onto new nodes."""
from __future__ import annotations

import numpy as np

from .collocation import radau
from .nlp import Problem
from .solution import Solution


def flat_guess(prob: Problem, alpha_nodes: np.ndarray) -> np.ndarray:
    """The flat disk on the material mesh: x = s = sqrt(2 alpha)."""
    rho = np.sqrt(2.0 * alpha_nodes)
    v = np.zeros(prob.n_variables)
    v[prob.var_slices["ds"]] = np.diff(rho)
    v[prob.var_slices["x"]] = prob.points(rho).ravel(order="F")
    return v


def s_of_alpha(sol: Solution):
    """Arc length as a function of material area on a solution, extended flat beyond its edge."""
    a_prev, s_prev = sol.alpha, sol.s
    a_e, s_e, x_e = a_prev[-1], s_prev[-1], sol.x[-1]

    def f(a):
        a = np.asarray(a, dtype=float)
        out = np.interp(a, a_prev, s_prev)
        beyond = a > a_e
        out[beyond] = s_e + np.sqrt(x_e ** 2 + 2.0 * (a[beyond] - a_e)) - x_e
        return out
    return f


def evaluate(sol: Solution, vals, S: np.ndarray):
    """Fields of `sol` (each its values at the pole and the collocation points, like sol.x) at
    arc lengths S in [0, s_edge], on its own collocation polynomials (degree d per interval);
    `vals` one array or a tuple of them (then a tuple back)."""
    d = sol.degree
    tau = radau(d)[0]
    s_nodes = np.concatenate([[0.0], sol.s[d::d]])
    n = s_nodes.size - 1
    k = np.clip(np.searchsorted(s_nodes, S, side="right") - 1, 0, n - 1)
    t = (S - s_nodes[k]) / (s_nodes[k + 1] - s_nodes[k])
    many = isinstance(vals, tuple)
    fields = vals if many else (vals,)
    out = [np.zeros(np.shape(S)) for _ in fields]
    for j in range(d + 1):          # Lagrange basis j on tau
        others = np.delete(tau, j)
        basis = np.prod([(t - o) / (tau[j] - o) for o in others], axis=0)
        for o, v in zip(out, fields):
            o += basis * v[k * d + j]
    return tuple(out) if many else out[0]


def transfer(prob: Problem, sol: Solution, nodes: np.ndarray):
    """(w, lam_g, lam_x): a warm start on new material nodes, resampling the previous curve in
    arc length on its own collocation polynomials. `sol` may come from another mesh size or
    degree (mesh refinement).

    Collocation multipliers are w_j times the costates, so lam_ij / w_j is interpolated in s;
    the area multipliers (the tension field) in alpha.
    """
    N, d = prob.structure.intervals, prob.structure.degree
    wq = radau(d)[4]
    s_new = s_of_alpha(sol)(nodes)
    S = prob.points(s_new)
    s_e = sol.s[-1]
    inside = S <= s_e

    X, Y, PSI = evaluate(sol, (sol.x, sol.y, sol.psi), np.minimum(S, s_e))
    w0 = np.empty(prob.n_variables)
    w0[0] = sol.w[0]
    vs = prob.var_slices
    w0[vs["ds"]] = np.diff(s_new)
    w0[vs["x"]] = np.where(inside, X, sol.x[-1] + (S - s_e)).ravel(order="F")
    w0[vs["y"]] = np.where(inside, Y, 0.0).ravel(order="F")
    w0[vs["psi"]] = np.where(inside, PSI, 0.0).ravel(order="F")
    lam = np.zeros(prob.n_constraints)
    N_old, d_old = sol.alpha_nodes.size - 1, sol.degree
    wq_old = radau(d_old)[4]
    S_old = sol.s[1:].reshape(N_old, d_old)       # rows: intervals, cols: points
    n_old = N_old * d_old
    for i, name in enumerate(("collocation_x", "collocation_y")):
        old = sol.lam_g[i * n_old:(i + 1) * n_old]
        costate = old.reshape(N_old, d_old, order="F") / wq_old[None, :]
        new = np.interp(S.ravel(), S_old.ravel(), costate.ravel()).reshape(N, d)
        lam[prob.constraint_slices[name]] = (new * wq[None, :]).ravel(order="F")
    old_area = sol.lam_g[2 * n_old:2 * n_old + N_old]
    lam[prob.constraint_slices["area"]] = np.interp(nodes[1:], sol.alpha_nodes[1:], old_area)
    if "load" in prob.constraint_slices:
        lam[prob.constraint_slices["load"]] = sol.lam_g[2 * n_old + N_old:][:1]
    if sol.lam_x.size == prob.n_variables:
        return w0, lam, sol.lam_x.copy()
    # bound multipliers on another mesh: only the fixed edge values carry one
    lam_x = np.zeros(prob.n_variables)
    for name in ("y", "psi"):
        lam_x[vs[name].stop - 1] = sol.lam_x[N_old + (3 if name == "psi" else 2) * n_old]
    return w0, lam, lam_x
