"""The energy functional, written once for every solver and check: its densities and the
registry of its terms.

Dimensionless (casmem.model.physics): lengths in R0, rigidities in k0 = k_bare, alpha =
a / (2 pi R0^2), energies E* = E / (2 pi k0). With dA = 2 pi R0^2 dalpha,

    E* = int [helfrich_density] dalpha + tension_work + int [pressure_density] dalpha,

W = k (H - C)^2 + kbar K with k twice the usual kappa (ENERGY_CONVENTION), plus the line
tension's 2 pi r(a_coat) tau at the coat edge. A uniform kbar is a boundary term (Gauss-Bonnet:
int K dA = 2 pi (1 - cos psi_edge), 0 for the flat patch edge, 4 pi on a closed surface), so only
the Gaussian modulus's step under the coat is a term of the minimized energy (docs/model.md); a
closed vesicle reports the bare kbar's constant 4 pi kbar_bare in its Gaussian energy. Every
function takes numpy arrays or CasADi expressions alike.

`REGISTRY` lists the terms. Both transcriptions (casmem.transcription.interval, which the IPOPT
NLP and the Newton path's condensed form are built from) and Problem.read sum them from it,
so a new term is one `Term` here (and its parameter in casmem.transcription.parameters.TABLE;
its shape-equation counterpart goes to casmem.verify).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

from .physics import sin

ENERGY_CONVENTION = ("W = k (H - C)^2 + kbar K, k = twice the usual kappa (paper's convention); "
                     "plus 2 pi r tau at the coat edge (line tension tau)")


def helfrich_density(k, h, c):
    """k (h - c)^2: the minimized bending energy per unit alpha."""
    return k * (h - c) ** 2


def bending_h2_density(k, h):
    """k h^2: the paper's "energy to deform the membrane" per unit alpha (reported, not minimized)."""
    return k * h ** 2


def excess_area(alpha_max, x_edge):
    """(A - pi R_edge^2) / (2 pi R0^2): the membrane area beyond the projected one."""
    return alpha_max - 0.5 * x_edge ** 2


def tension_work(lam0, alpha_max, x_edge):
    """lambda0 (A - pi R_edge^2) / (2 pi k0): the work against the edge tension."""
    return lam0 * excess_area(alpha_max, x_edge)


def gaussian_curvature_density(dpsi, sin_psi, x):
    """K = psi' sin psi / x: the Gaussian curvature (K R0^2), whose integral per unit alpha is the
    turning of the tangent, K dalpha = d(1 - cos psi)."""
    return dpsi * sin_psi / x


CLOSED_SURFACE_GAUSS_BONNET = 2.0     # int K dalpha = int K dA / (2 pi R0^2) = 4 pi / (2 pi): a sphere's topology


def line_tension_energy(tau, x_coat_edge):
    """tau~ x(a_coat) = 2 pi r(a_coat) tau / (2 pi k0): the line tension's energy, tau~ = tau R0 / k0."""
    return tau * x_coat_edge


def volume_density(x, sin_psi):
    """dV/dalpha / (2 pi R0^3) = (x / 2) sin psi, V = pi int r^2 dz (between the membrane and
    z = 0); the pressure term is p~ times its integral."""
    return 0.5 * x * sin_psi


# --- the registry ------------------------------------------------------------------------------
AREA = "area"     # Term.where: a density per unit alpha, integrated over the patch
EDGE = "edge"     # Term.where: a value at the patch edge's node (the last material node)
CLOSED = "closed"   # Term.where: a constant of a closed surface's topology (value(None, par)), vesicles only
# (or the name of a per-interval selector in the parameter table, casmem.transcription.
# parameters: 1 on the interval that ends at the node meant, e.g. the coat edge's)


@dataclass(frozen=True)
class Term:
    """One energy term E = coefficient * M (coefficient 1 if None).

    M, the term's `measure`, is int value dalpha over the patch (where = AREA: `value` is a
    density of the pointwise fields) or `value` at a node (where = EDGE, or a selector
    parameter's name: of the node's x, y, alpha). `value(f, par)`: f has the fields x, y, psi, dpsi (psi'), h, alpha, coat (the coat
    switch S), c, k (casmem.transcription.interval.Fields; a node: x, y, alpha), par(name) the
    NLP parameter's symbol. Terms with the same measure name share it (computed once).
    needs: the structure flag (casmem.transcription.structure.Structure) without which the term
    is zero (and not built); reads: the parameters `value` reads besides the coefficient (a
    term left out reports its measure, e.g. the volume without the pressure term, only if it
    reads none).
    cost: minimized; total: in the reported total energy; reported: an energy_<name>_kBT output
    (True), or the name of the term whose reported energy it adds to (a part of that term)."""
    name: str
    where: str
    value: Callable
    coefficient: Optional[str] = None
    measure: Optional[str] = None
    needs: Optional[str] = None
    reads: tuple = ()
    cost: bool = True
    total: bool = True
    reported: object = True        # bool, or another term's name

    @property
    def measure_name(self) -> str:
        return self.measure or self.name

    @property
    def parameters(self) -> tuple:
        return self.reads + ((self.coefficient,) if self.coefficient else ())


# Sums run in this order (the minimized cost, the reported total).
REGISTRY = (
    Term("helfrich", AREA, lambda f, par: helfrich_density(f.k, f.h, f.c)),
    Term("bending_H2", AREA, lambda f, par: bending_h2_density(f.k, f.h), cost=False, total=False),
    # the work against the edge tension lambda0 (reported); edge_work is what is minimized: its
    # coefficient lam_e is lambda0 for the natural edge condition, moved by the paper edge's
    # fixed point otherwise (docs/model.md, docs/edge-condition.md)
    Term("tension", EDGE, lambda n, par: excess_area(n.alpha, n.x), coefficient="lam0",
         measure="excess_area", cost=False),
    Term("edge_work", EDGE, lambda n, par: excess_area(n.alpha, n.x), coefficient="lam_edge",
         measure="excess_area", total=False, reported=False),
    Term("pressure", AREA, lambda f, par: volume_density(f.x, sin(f.psi)), coefficient="pressure",
         measure="volume", needs="pressure"),
    # int kbar K dalpha with kbar = kbar_bare + (kbar_coat - kbar_bare) S: the bare part is the
    # Gauss-Bonnet boundary term kbar_bare (1 - cos psi_edge) = 0 (psi = 0 at the patch edge), so
    # the term is the step times int S K dalpha (its measure: dE*/dkbar_coat by the envelope theorem)
    Term("gaussian", AREA, lambda f, par: f.coat * gaussian_curvature_density(f.dpsi, sin(f.psi), f.x),
         coefficient="kbar_step", measure="coat_gaussian_curvature", needs="gaussian"),
    # the bare kbar's part on a closed surface, kbar_bare int K dalpha = 2 kbar_bare (Gauss-Bonnet, exact):
    # a constant of the topology, so not minimized (the quadrature's gradient of int K is not zero);
    # reported in energy_gaussian, which is then int kbar K dA; on a patch the part is 0 (flat edge)
    Term("gaussian_uniform", CLOSED, lambda f, par: CLOSED_SURFACE_GAUSS_BONNET, coefficient="kbar_bare",
         measure="closed_gauss_bonnet", needs="vesicle", cost=False, reported="gaussian"),
    # 2 pi r tau at the coat edge's material node (sharp: the node a selector parameter picks)
    Term("line_tension", "coat_edge_node", lambda n, par: n.x, coefficient="line_tension",
         measure="coat_edge_radius", needs="line_tension"),
)
TERMS = tuple(t.name for t in REGISTRY if t.reported is True) + ("total",)   # energy_kBT keys


def reported(values: dict) -> dict:
    """The reported energies from the terms' values: those with `reported` (a part added to the
    term it names), and total (the terms with `total`, summed in registry order); a term missing
    from `values` is left out."""
    out = {}
    for t in REGISTRY:
        if t.reported and t.name in values:
            key = t.name if t.reported is True else t.reported
            out[key] = values[t.name] if key not in out else out[key] + values[t.name]
    total = None
    for t in REGISTRY:
        if t.total and t.name in values:
            total = values[t.name] if total is None else total + values[t.name]
    out["total"] = total
    return out


def cost(values: dict):
    """The minimized cost from the values of the terms present (registry order)."""
    out = None
    for t in REGISTRY:
        if t.cost and t.name in values:
            out = values[t.name] if out is None else out + values[t.name]
    return out


def totals(helfrich, bending_h2, tension, pressure) -> dict:
    """The reported energy terms (dimensionless); total = helfrich + tension + pressure."""
    return reported({"helfrich": helfrich, "bending_H2": bending_h2, "tension": tension,
                     "pressure": pressure})


def to_kBT(e, dim, kbt: float):
    """A dimensionless energy (units of 2 pi k0) in kBT (kbt in pN nm)."""
    return e * (dim.energy_unit_pN_nm / kbt)
