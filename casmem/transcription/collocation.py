"""Legendre-Gauss-Radau collocation on [0, 1]: points, differentiation and quadrature."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import casadi as ca


@lru_cache(maxsize=None)
def radau(degree: int):
    """Return (tau, D, Dfull, A, w).

    tau: d+1 points, tau[0] = 0 and tau[1:] the Radau points (tau[d] = 1).
    D:   d x (d+1), derivative of the interpolant at tau[1:].
    Dfull: (d+1) x (d+1), derivative at all points (row 0 = at the interval start).
    A:   d x d, integration matrix: z(tau_j) - z(0) = sum_k A[j,k] z'(tau_k).
    w:   quadrature weights (last row of A).
    """
    tau = np.array([0.0] + ca.collocation_points(degree, "radau"))
    n = degree + 1
    Dfull = np.zeros((n, n))
    for k in range(n):
        others = np.delete(tau, k)
        coeff = np.poly(others) / np.prod(tau[k] - others)
        dcoeff = np.polyder(coeff)
        Dfull[:, k] = np.polyval(dcoeff, tau)
    D = Dfull[1:, :]
    A = np.linalg.inv(D[:, 1:])
    w = A[-1, :].copy()
    for arr in (tau, Dfull, D, A, w):
        arr.setflags(write=False)
    return tau, D, Dfull, A, w


def lagrange_eval(tau: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Evaluate interpolants through (tau, values[..., :]) at points t (last axis)."""
    out = np.zeros(values.shape[:-1] + (len(t),))
    for k in range(len(tau)):
        others = np.delete(tau, k)
        basis = np.prod([(t - o) / (tau[k] - o) for o in others], axis=0)
        out += values[..., k:k + 1] * basis
    return out
