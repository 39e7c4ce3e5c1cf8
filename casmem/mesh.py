"""Material meshes: the node areas alpha_0 = 0 < ... < alpha_N = alpha_max.

Nodes are placed by equidistributing a monitor function in the flat radius
rho = sqrt(2 alpha) (which is the arc length of the flat patch, so the pole is
regular): uniform in the bud, coarsening in the far field, and clustered on the
coat edge, where C and k jump over a width 1/gamma in alpha. A node always sits
exactly on the coat edge alpha0, so the mesh moves with the coat when its area
is scanned (node positions are NLP parameters: no rebuild).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeshSpec:
    intervals: int = 240          # number of material intervals N
    degree: int = 3               # Radau collocation degree
    edge_cluster: float = 12.0    # monitor amplitude at the coat edge (0: no clustering)
    edge_width: float = 3.0       # cluster half width in units of the tanh width
    far_field: float = 4.0        # monitor decays like 1/(1 + d/far_field) beyond the bud (R0 units)
    adapt: bool = True            # re-place nodes in the arc length of the previous solution


def _monitor(rho, rho_c, width, spec: MeshSpec):
    bud = rho_c + 2.0
    far = 1.0 / (1.0 + np.maximum(rho - bud, 0.0) / spec.far_field)
    edge = spec.edge_cluster / np.cosh(np.clip((rho - rho_c) / width, -300, 300)) ** 2 if spec.edge_cluster > 0 else 0.0
    return far + edge


def _equidistribute(a, b, n, fun):
    """n intervals on [a, b] with equal integral of fun."""
    t = np.linspace(a, b, 4001)
    m = fun(t)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(t))])
    return np.interp(np.linspace(0.0, cum[-1], n + 1), cum, t)


def material_nodes(alpha_max: float, alpha0: float, gamma: float, spec: MeshSpec) -> np.ndarray:
    """Node areas (length N+1) with a node exactly at the coat edge alpha0."""
    n = spec.intervals
    rho_max = np.sqrt(2.0 * alpha_max)
    if not (0.0 < alpha0 < alpha_max):
        rho = _equidistribute(0.0, rho_max, n, lambda r: _monitor(r, -1e9, 1.0, spec))
        return 0.5 * rho ** 2
    rho_c = np.sqrt(2.0 * alpha0)
    # tanh width 1/gamma in alpha is 1/(gamma rho_c) in rho
    width = spec.edge_width / (gamma * max(rho_c, 0.25))
    fun = lambda r: _monitor(r, rho_c, width, spec)
    t = np.linspace(0.0, rho_max, 20001)
    m = fun(t)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(t))])
    frac = np.interp(rho_c, t, cum) / cum[-1]
    n_in = int(np.clip(round(frac * n), 2, n - 2))
    inner = _equidistribute(0.0, rho_c, n_in, fun)
    outer = _equidistribute(rho_c, rho_max, n - n_in, fun)
    rho = np.concatenate([inner, outer[1:]])
    alpha = 0.5 * rho ** 2
    alpha[0], alpha[n_in], alpha[-1] = 0.0, alpha0, alpha_max
    return alpha


def adapted_nodes(s_of_alpha, alpha_max: float, alpha0: float, gamma: float, spec: MeshSpec) -> np.ndarray:
    """Nodes equidistributed in the arc length of a previous shape s(alpha).

    The flat patch has s = sqrt(2 alpha) = rho, where this is `material_nodes`. In a
    closed bud the neck has small r, so a material interval there spans a long arc
    (ds/dalpha = 1/r): equidistributing in the arc length of the previous solution
    keeps the neck resolved as it closes. `s_of_alpha` is a callable alpha -> s.
    """
    n = spec.intervals
    a_f = np.concatenate([np.linspace(0.0, 1.0, 2001) ** 2 * alpha_max])
    s_f = s_of_alpha(a_f)
    s_max = s_f[-1]
    has_coat = 0.0 < alpha0 < alpha_max
    s_c = float(s_of_alpha(np.array([alpha0]))[0]) if has_coat else -1e9
    if has_coat:
        i = np.searchsorted(a_f, alpha0)
        i = min(max(i, 1), a_f.size - 1)
        dsda = (s_f[i] - s_f[i - 1]) / max(a_f[i] - a_f[i - 1], 1e-300)
        width = spec.edge_width * dsda / gamma
    else:
        width = 1.0
    fun = lambda s: _monitor(s, s_c, width, spec)
    if not has_coat:
        s_nodes = _equidistribute(0.0, s_max, n, fun)
    else:
        t = np.linspace(0.0, s_max, 20001)
        m = fun(t)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(t))])
        frac = np.interp(s_c, t, cum) / cum[-1]
        n_in = int(np.clip(round(frac * n), 2, n - 2))
        s_nodes = np.concatenate([_equidistribute(0.0, s_c, n_in, fun),
                                  _equidistribute(s_c, s_max, n - n_in, fun)[1:]])
    alpha = np.interp(s_nodes, s_f, a_f)
    alpha[0], alpha[-1] = 0.0, alpha_max
    if has_coat:
        alpha[n_in] = alpha0
    if np.any(np.diff(alpha) <= 0):
        raise ValueError("adapted mesh is not monotone")
    return alpha
