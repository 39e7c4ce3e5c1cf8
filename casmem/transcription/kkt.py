"""The KKT matrix of a Problem at a primal-dual point (stability and sensitivities)."""
from __future__ import annotations

import weakref

import casadi as ca
import numpy as np

from .nlp import Problem

_FUNCTIONS = weakref.WeakKeyDictionary()    # Problem -> its KKT Function, built on first use


def kkt_matrix(prob: Problem, w: np.ndarray, lam_g: np.ndarray, p: np.ndarray):
    """The KKT matrix [[H, J^T], [J, 0]] at (w, lam_g) over the variables the bounds do not fix
    (H: Hessian of the Lagrangian f + lam_g.g, J: constraint Jacobian), as a scipy sparse
    matrix, and the number of those variables."""
    import scipy.sparse as sp
    H, J = (sp.csc_matrix(m) for m in _hessian_jacobian(prob, w, lam_g, p))
    free = prob.lbx != prob.ubx
    Hf, Jf = H[free][:, free], J[:, free]
    return sp.bmat([[Hf, Jf.T], [Jf, None]], format="csc"), Hf.shape[0]


def _hessian_jacobian(prob: Problem, w, lam_g, p):
    """(H, J) over all the variables, scipy sparse."""
    fn = _FUNCTIONS.get(prob)
    if fn is None:
        nlp = prob.nlp
        lam = ca.MX.sym("lam", nlp["g"].numel())
        hess = ca.hessian(nlp["f"] + ca.dot(lam, nlp["g"]), nlp["x"])[0]
        fn = _FUNCTIONS[prob] = ca.Function("kkt", [nlp["x"], lam, nlp["p"]],
                                                [hess, ca.jacobian(nlp["g"], nlp["x"])])
    return tuple(m.sparse() for m in fn(w, lam_g, p))


def hessian_and_jacobian(prob: Problem, w: np.ndarray, lam_g: np.ndarray, p: np.ndarray):
    """(H, J) as dense arrays over all the variables (fixed ones included): the Hessian of the
    Lagrangian f + lam_g.g and the constraint Jacobian at (w, lam_g)."""
    return tuple(m.toarray() for m in _hessian_jacobian(prob, w, lam_g, p))
