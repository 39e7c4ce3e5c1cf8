"""The NLP parameter table: every numeric input of the NLP, once.

Every numeric input is an NLP parameter, so a continuation step only re-solves (and the
Newton path's predictor covers a change of any of them). `TABLE` gives each parameter's name,
size (one value, or one per material node), the structure flag that includes it and where its
value comes from. Problem.parameter_vector fills the vector from it (in table order),
Problem.symbol / Problem.value read it by name, and the condensed form's stage parameters are
those of its entries that the interval model reads (casmem.transcription.condensed).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .mesh import edge_index


SCALAR, NODES, INTERVALS = "scalar", "nodes", "intervals"     # Parameter.size


@dataclass(frozen=True)
class Source:
    """What a parameter's value is made of: the dimensionless scene (casmem.model.physics.
    Dimensionless; None when parameters move to another mesh), the solve's own inputs and the
    values of the scalar parameters set already (`scalar(name)`)."""
    dim: object
    alpha_nodes: np.ndarray
    load_target: float
    band: tuple
    lam_edge: Optional[float]
    scalar: Callable


def _scene(attr: str) -> Callable:
    return lambda src: getattr(src.dim, attr)


def coat_edge_selector(src) -> np.ndarray:
    """1 on the interval that ends at the coat edge's material node (the mesh always has a node
    there, casmem.transcription.mesh), 0 elsewhere; all 0 without a coat (alpha0 = 0: the edge is
    the pole, r = 0)."""
    nodes = np.asarray(src.alpha_nodes, float)
    out = np.zeros(nodes.size - 1)
    a0 = src.scalar("alpha0")
    if 0.0 < a0 < nodes[-1]:
        i = edge_index(nodes, a0)
        if i is None:
            raise ValueError(f"no mesh node on the coat edge alpha0 = {a0:g}: the line tension needs one")
        out[i - 1] = 1.0
    return out


@dataclass(frozen=True)
class Parameter:
    """One NLP parameter. value(src): its value (a Source). size: SCALAR, NODES (one per
    material node, N + 1) or INTERVALS (one per interval, N: e.g. a selector of the interval
    that ends at a node an energy term is evaluated at, computed from the nodes and the scalars).
    needs: the structure flag that includes it (None: every NLP); neutral: the value an NLP
    without it stands for (a scene with another value is refused)."""
    name: str
    doc: str
    value: Callable
    needs: Optional[str] = None
    size: str = SCALAR
    neutral: Optional[float] = None


TABLE = (
    Parameter("alpha_nodes", "the material node areas alpha_0 = 0 < ... < alpha_N = alpha_max",
              lambda src: src.alpha_nodes, size=NODES),
    Parameter("alpha0", "coat area / (2 pi R0^2)", _scene("alpha0")),
    Parameter("gamma", "coat edge sharpness (per unit alpha)", _scene("gamma")),
    Parameter("c0", "C0 R0, the coat's spontaneous curvature", _scene("c0")),
    Parameter("lam0", "lambda0 R0^2 / k0, the edge tension (the reported tension work)", _scene("lam0")),
    Parameter("lam_edge", "lam_e, the coefficient of the minimized edge work (lam0: the natural edge)",
              lambda src: src.dim.lam0 if src.lam_edge is None else src.lam_edge),
    Parameter("k_ratio", "k_coat / k_bare", _scene("k_ratio"), needs="rigidity", neutral=1.0),
    Parameter("pressure", "p R0^3 / k0", _scene("pressure"), needs="pressure", neutral=0.0),
    Parameter("load_target", "the load's prescribed displacement (dimensionless)", lambda src: src.load_target,
              needs="load"),
    Parameter("band_start", "the collar band's first material area (alpha)", lambda src: src.band[0],
              needs="load"),
    Parameter("band_stop", "the collar band's last material area (alpha)", lambda src: src.band[1],
              needs="load"),
    Parameter("kbar_step", "(kbar_coat - kbar_bare) / k0, the Gaussian modulus's step under the coat",
              lambda src: src.dim.kbar_coat - src.dim.kbar_bare, needs="gaussian", neutral=0.0),
    Parameter("line_tension", "tau R0 / k0, the line tension at the coat edge", _scene("line_tension"),
              needs="line_tension", neutral=0.0),
    Parameter("coat_edge_node", "1 on the interval that ends at the coat edge's node", coat_edge_selector,
              needs="line_tension", size=INTERVALS),
    # a closed vesicle (casmem.transcription.vesicle)
    Parameter("c_bare", "C R0, the membrane's own spontaneous curvature outside the coat", _scene("c_bare"),
              needs="vesicle", neutral=0.0),
    Parameter("kbar_bare", "kbar_bare / k0, the membrane's Gaussian modulus (a closed surface's constant 2 kbar_bare)",
              _scene("kbar_bare"), needs="vesicle"),
    Parameter("volume_target", "V / (2 pi R0^3) = 2 v / 3, the prescribed volume", _scene("volume"),
              needs="vesicle"),
    Parameter("area_difference_target", "int h dalpha = 2 m, the prescribed area difference (bilayer coupling)",
              _scene("area_difference"), needs="area_difference"),
)


def by_name(name: str) -> Parameter:
    return next(p for p in TABLE if p.name == name)


def _size(par: Parameter, intervals: int) -> int:
    return {SCALAR: 1, NODES: intervals + 1, INTERVALS: intervals}[par.size]


def layout(structure) -> tuple[dict, int]:
    """({name: slice} of the parameters present in this structure's NLP, the vector's size)."""
    out, off = {}, 0
    for par in TABLE:
        if structure.has(par.needs):
            n = _size(par, structure.intervals)
            out[par.name] = slice(off, off + n)
            off += n
    return out, off


def _fill(p, slices, src, values=None):
    """Set every present parameter of p from src, scalars and nodes first (the interval
    parameters are made of them); values: copy the scalars from there instead."""
    for kind in (SCALAR, NODES, INTERVALS):
        for par in TABLE:
            if par.size != kind:
                continue
            if par.name in slices:
                p[slices[par.name]] = values(par.name) if values is not None and kind == SCALAR else par.value(src)
            elif par.neutral is not None and values is None and par.value(src) != par.neutral:
                raise ValueError(f"this NLP was built without {par.name} ({par.doc}): it must be {par.neutral:g}")
    return p


def vector(structure, dim, alpha_nodes, load_target: float = 0.0, band=(0.0, 0.0),
           lam_edge: Optional[float] = None) -> np.ndarray:
    """The parameter vector of this structure's NLP (lam_edge None: lam0, the natural edge)."""
    slices, size = layout(structure)
    p = np.zeros(size)
    src = Source(dim, alpha_nodes, load_target, band, lam_edge, lambda name: float(p[slices[name]][0]))
    return _fill(p, slices, src)


def transferred(p: np.ndarray, slices_from: dict, slices_to: dict, size_to: int, alpha_nodes) -> np.ndarray:
    """The parameters p of one NLP in another of the same terms on other nodes (`alpha_nodes`):
    the scalars copied, the node and interval parameters made for the new nodes."""
    scalar = lambda name: float(p[slices_from[name]][0])
    src = Source(None, alpha_nodes, None, None, None, scalar)
    return _fill(np.zeros(size_to), slices_to, src, values=scalar)
