"""Closed-form small-slope (linearized Monge gauge) solution: an independent check.

Scene: sharp step coat C = C0 for r < rc, 0 outside; rigidity k_coat inside, k_bare outside
(the general case costs nothing; the usual check uses a uniform k), tension lambda0, pressure p
(optional; + p V in E, V = pi int r^2 dz = -int z dA, which adds the particular solution
w = -p / lambda0 and - (p/2) int z dA to the minimum energy below),
a patch of flat radius R with z(R) = 0, z'(R) = 0, regular at r = 0. Small-slope energy

    E = int [ k (lap z / 2 - C)^2 + (lambda0 / 2) |grad z|^2 ] dA ,

where lap z / 2 = H to leading order (sign convention psi ~ dz/dr: a coat with C0 > 0 gives
z(0) < 0 and H(0) > 0) and (lambda0/2) int |grad z|^2 dA is the small-slope form of
lambda0 (A - pi R_edge^2).

Derivation (w = lap z, M = k (w/2 - C) the bending moment):
  delta E = int [ M delta w + lambda0 grad z . grad delta z ] dA
          = int [ lap M - lambda0 w ] delta z dA + interface/boundary terms.
  Euler-Lagrange in each region: (k/2) lap w = lambda0 w, i.e. lap w = q^2 w, q^2 = 2 lambda0 / k.
  Regular inside: w = A I0(q_in r); outside: w = B I0(q r) + D K0(q r).
  At r = rc (delta z and its slope continuous and arbitrary): [M] = 0 and [dM/dr] = 0, i.e.
      k_in (w_in/2 - C0) = k_out w_out/2,     k_in w_in' = k_out w_out'
  (with uniform k: w - 2C and its derivative continuous, i.e. H - C and (H - C)' continuous).
  Edge: r z'(r) = int_0^r w t dt, so z'(R) = 0 <=> int_0^R w r dr = 0; z(R) = 0 fixes the constant.
  Energy at the minimum: E = Q - L + int k C^2 with Q quadratic, L = int k C w linear, and
  2Q = L at the minimizer, so E = int k C^2 dA - (1/2) int k C w dA
                               = 2 pi k_in C0 [C0 rc^2/2 - rc z'(rc)/2].

Everything here is dimensionless (lengths / R0, curvatures * R0, rigidities / k_bare, tension
lambda0 R0^2 / k_bare, energies / (2 pi k_bare)); rc = sqrt(2 alpha0), R = sqrt(2 alpha_max)
(material area ~ pi r^2 to leading order). Exponentially scaled Bessel functions keep q R ~ 100
free of overflow: coefficients are stored relative to exp(q_in rc) (inside), exp(q R) (the I0
part outside) and exp(-q rc) (the K0 part outside).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from scipy import special as sps
from scipy import integrate

from ..model import energy
from ..model.physics import Dimensionless

__all__ = ["LinearSolution", "linear_solution"]


@dataclass(frozen=True)
class LinearSolution:
    """Small-slope solution. Callables z(r), dz(r), H(r) take dimensionless r in [0, R]."""
    c0: float
    k_in: float
    k_out: float
    lam0: float
    rc: float
    R: float
    q_in: float
    q_out: float
    pressure: float
    a: float            # scaled coefficients (see module docstring)
    b: float
    d: float
    h0: float           # H(0) R0
    y0: float           # z(0) / R0
    energy: float       # total small-slope E / (2 pi k_bare), closed form
    helfrich: float     # int k (H - C)^2 dA / (2 pi k_bare), by quadrature
    tension: float      # lam0 int |z'|^2 / 2 r dr, by quadrature
    pressure_energy: float  # p V / (2 pi k0) = -p int z r dr
    r: np.ndarray = field(repr=False)     # a convenience grid with its fields
    z_r: np.ndarray = field(repr=False)
    dz_r: np.ndarray = field(repr=False)
    H_r: np.ndarray = field(repr=False)

    # --- pieces ------------------------------------------------------------
    def _w_in(self, r):
        qi = self.q_in
        return self.a * sps.i0e(qi * r) * np.exp(qi * (r - self.rc))

    def _w_out(self, r):
        q = self.q_out
        return (self.b * sps.i0e(q * r) * np.exp(q * (r - self.R))
                + self.d * sps.k0e(q * r) * np.exp(-q * (r - self.rc)))

    def _dz_in(self, r):
        qi = self.q_in
        return self.a * sps.i1e(qi * r) * np.exp(qi * (r - self.rc)) / qi

    def _G(self):
        q, rc = self.q_out, self.rc
        return rc * self._dz_in(rc) - rc * (self.b * sps.i1e(q * rc) * np.exp(q * (rc - self.R))
                                            - self.d * sps.k1e(q * rc)) / q

    def _dz_out(self, r):
        q = self.q_out
        return ((self.b * sps.i1e(q * r) * np.exp(q * (r - self.R))
                 - self.d * sps.k1e(q * r) * np.exp(-q * (r - self.rc))) / q + self._G() / r)

    def _z_out(self, r):
        q, R, rc = self.q_out, self.R, self.rc
        tI = self.b * (sps.i0e(q * r) * np.exp(q * (r - R)) - sps.i0e(q * R))
        tK = self.d * (sps.k0e(q * r) * np.exp(-q * (r - rc)) - sps.k0e(q * R) * np.exp(-q * (R - rc)))
        return (tI + tK) / q ** 2 + self._G() * np.log(r / R)

    def _z_in(self, r):
        qi, rc = self.q_in, self.rc
        return (self.a * (sps.i0e(qi * r) * np.exp(qi * (r - rc)) - sps.i0e(qi * rc)) / qi ** 2
                + self._z_out(rc))

    # --- public callables -------------------------------------------------------
    @property
    def _wp(self):
        return -self.pressure / self.lam0

    def w(self, r):
        """lap z = 2 H."""
        r = np.asarray(r, float)
        inside = r < self.rc
        ro = np.where(inside, self.rc, r)
        return np.where(inside, self._w_in(np.minimum(r, self.rc)), self._w_out(ro)) + self._wp

    def H(self, r):
        return 0.5 * self.w(r)

    def dz(self, r):
        r = np.asarray(r, float)
        inside = r < self.rc
        ro = np.where(inside, self.rc, r)
        return (np.where(inside, self._dz_in(np.minimum(r, self.rc)), self._dz_out(ro))
                + 0.5 * self._wp * r)

    def z(self, r):
        r = np.asarray(r, float)
        inside = r < self.rc
        ro = np.where(inside, self.rc, r)
        return (np.where(inside, self._z_in(np.minimum(r, self.rc)), self._z_out(ro))
                + 0.25 * self._wp * (r * r - self.R ** 2))

    def C(self, r):
        return np.where(np.asarray(r) < self.rc, self.c0, 0.0)

    def k(self, r):
        return np.where(np.asarray(r) < self.rc, self.k_in, self.k_out)


def linear_solution(dim: Dimensionless, n_grid: int = 2001) -> LinearSolution:
    """Small-slope solution for the scene `dim` (gamma is ignored: sharp step).

    Uses k_in = dim.k_ratio inside the coat and 1 outside (uniform k when k_ratio = 1).
    """
    if dim.lam0 <= 0:
        raise ValueError("the Bessel solution needs lam0 > 0")
    if not (0 < dim.alpha0 < dim.alpha_max):
        raise ValueError("need 0 < alpha0 < alpha_max")
    c0, lam0 = float(dim.c0), float(dim.lam0)
    k_in, k_out = float(dim.k_ratio), 1.0
    rc, R = math.sqrt(2.0 * dim.alpha0), math.sqrt(2.0 * dim.alpha_max)
    qi, q = math.sqrt(2.0 * lam0 / k_in), math.sqrt(2.0 * lam0 / k_out)
    eI = math.exp(q * (rc - R))          # I(q rc)/I-scale at R
    eK = math.exp(-q * (R - rc))          # K(q R)/K-scale at rc
    # unknowns (a, b, d)
    Mx = np.array([
        # moment continuity: k_in (w_in/2 - c0) = k_out w_out/2
        [k_in * sps.i0e(qi * rc), -k_out * sps.i0e(q * rc) * eI, -k_out * sps.k0e(q * rc)],
        # shear continuity: k_in w_in' = k_out w_out'
        [k_in * qi * sps.i1e(qi * rc), -k_out * q * sps.i1e(q * rc) * eI, k_out * q * sps.k1e(q * rc)],
        # int_0^R w r dr = 0
        [rc * sps.i1e(qi * rc) / qi,
         (R * sps.i1e(q * R) - rc * sps.i1e(q * rc) * eI) / q,
         -(R * sps.k1e(q * R) * eK - rc * sps.k1e(q * rc)) / q],
    ])
    pr = float(dim.pressure)
    wp = -pr / lam0            # particular solution of (k/2) lap w = lam0 w + p (both regions)
    rhs = np.array([2.0 * k_in * c0 - (k_in - k_out) * wp, 0.0, -0.5 * wp * R * R])
    a, b, d = np.linalg.solve(Mx, rhs)

    proto = LinearSolution(c0, k_in, k_out, lam0, rc, R, qi, q, pr, a, b, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                           np.empty(0), np.empty(0), np.empty(0), np.empty(0))
    h0 = float(proto.H(0.0))
    y0 = float(proto.z(0.0))
    opts = dict(limit=400, epsabs=0.0, epsrel=1e-12)
    zr = (integrate.quad(lambda r: float(proto.z(r)) * r, 0.0, rc, **opts)[0]
          + integrate.quad(lambda r: float(proto.z(r)) * r, rc, R, **opts)[0])
    pressure_energy = -pr * zr          # p V / (2 pi k0), V = pi int r^2 dz = -2 pi int z r dr
    e_min = (k_in * c0 * (0.5 * c0 * rc ** 2 - 0.5 * rc * float(proto.dz(rc)))
             - 0.5 * pr * zr)

    def helf(r):
        return float(energy.helfrich_density(proto.k(r), proto.H(r), proto.C(r)) * r)

    def tens(r):       # the small-slope form of lambda0 (A - pi R_edge^2)
        return float(0.5 * lam0 * proto.dz(r) ** 2 * r)

    helfrich = (integrate.quad(helf, 0.0, rc, **opts)[0] + integrate.quad(helf, rc, R, **opts)[0])
    tension = (integrate.quad(tens, 0.0, rc, **opts)[0] + integrate.quad(tens, rc, R, **opts)[0])

    # a grid clustered near the pole and the coat edge
    g1 = np.linspace(0.0, rc, n_grid // 3)
    g2 = rc + (R - rc) * np.linspace(0.0, 1.0, n_grid - n_grid // 3 + 1)[1:] ** 2
    r = np.concatenate([g1, g2])
    return LinearSolution(c0, k_in, k_out, lam0, rc, R, qi, q, pr, a, b, d, h0, y0, e_min,
                          helfrich, tension, pressure_energy, r, proto.z(r), proto.dz(r), proto.H(r))
