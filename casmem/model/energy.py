"""The energy functional, written once for every solver and check.

Dimensionless (casmem.model.physics): lengths in R0, rigidities in k0 = k_bare, alpha =
a / (2 pi R0^2), energies E* = E / (2 pi k0). With dA = 2 pi R0^2 dalpha,

    E* = int [helfrich_density] dalpha + tension_work + int [pressure_density] dalpha,

W = k (H - C)^2 with k twice the usual kappa (ENERGY_CONVENTION). The Gaussian term is
omitted: with a uniform kbar it is a constant boundary term for this geometry. Every
function takes numpy arrays or CasADi expressions alike.
"""
from __future__ import annotations

ENERGY_CONVENTION = "W = k (H - C)^2, k = twice the usual kappa (paper's convention)"
TERMS = ("helfrich", "bending_H2", "tension", "pressure", "total")   # energy_kBT keys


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


def volume_density(x, sin_psi):
    """dV/dalpha / (2 pi R0^3) = (x / 2) sin psi, V = pi int r^2 dz (between the membrane and
    z = 0); the pressure term is p~ times its integral."""
    return 0.5 * x * sin_psi


def totals(helfrich, bending_h2, tension, pressure) -> dict:
    """The reported energy terms (dimensionless); total = helfrich + tension + pressure."""
    return {"helfrich": helfrich, "bending_H2": bending_h2, "tension": tension,
            "pressure": pressure, "total": helfrich + tension + pressure}


def to_kBT(e, dim, kbt: float):
    """A dimensionless energy (units of 2 pi k0) in kBT (kbt in pN nm)."""
    return e * (dim.energy_unit_pN_nm / kbt)
