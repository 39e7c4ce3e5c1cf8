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


def piecewise_polynomial(sol: Solution, s_query: np.ndarray):
    """A function vals -> vals at `s_query` (arc lengths within the solution) that evaluates
    the solution's own collocation polynomials: on interval i, the degree-d interpolant through
    its start point and its d Radau points (vals laid out like Solution.x)."""
    d = sol.degree
    tau = radau(d)[0]
    n_int = sol.alpha_nodes.size - 1
    s_nodes = sol.s[::d]                        # the pole, then every interval's end
    i = np.clip(np.searchsorted(s_nodes, s_query, side="right") - 1, 0, n_int - 1)
    t = (s_query - s_nodes[i]) / (s_nodes[i + 1] - s_nodes[i])
    basis = np.empty((tau.size, t.size))
    for k in range(tau.size):
        others = np.delete(tau, k)
        basis[k] = np.prod((t[None, :] - others[:, None]) / (tau[k] - others)[:, None], axis=0)
    rows = i[:, None] * d + np.arange(d + 1)[None, :]      # point indices of each interval

    def evaluate(vals):
        return np.einsum("qk,kq->q", np.asarray(vals)[rows], basis)
    return evaluate


def transfer(prob: Problem, sol: Solution, nodes: np.ndarray):
    """(w, lam_g, lam_x): a warm start on new material nodes, resampling the previous curve in
    arc length. `sol` may come from another mesh size or degree (mesh refinement).

    The meridian is resampled on the old solution's own collocation polynomials (the discrete
    solution itself, degree d in s on each interval). Collocation multipliers are w_j times the
    costates, so lam_ij / w_j is interpolated in s; the area multipliers (the tension field) in
    alpha.
    """
    N, d = prob.structure.intervals, prob.structure.degree
    wq = radau(d)[4]
    s_new = s_of_alpha(sol)(nodes)
    S = prob.points(s_new)
    s_e = sol.s[-1]
    inside = S <= s_e

    evaluate = piecewise_polynomial(sol, np.minimum(S, s_e).ravel())

    def resample(vals, beyond):
        return np.where(inside, evaluate(vals).reshape(S.shape), beyond)
    w0 = np.empty(prob.n_variables)
    w0[0] = sol.w[0]
    vs = prob.var_slices
    w0[vs["ds"]] = np.diff(s_new)
    w0[vs["x"]] = resample(sol.x, sol.x[-1] + (S - s_e)).ravel(order="F")
    w0[vs["y"]] = resample(sol.y, 0.0).ravel(order="F")
    w0[vs["psi"]] = resample(sol.psi, 0.0).ravel(order="F")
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
