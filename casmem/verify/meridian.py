"""External meridians for `casmem check --external`: a CSV of (r, z) in nm is rebuilt as a
smooth curve (arc length, angle and curvature by splines, Meridian) and scored for a scene: its
energy with casmem's conventions, its force-balance residual, whether its area and edge fit the
scene, and its distance to casmem's solution of the same scene (external_check).

Thresholds (documented in README.md, written into check.json): "consistent" is a max normal
distance to casmem's meridian <= 0.5 nm, area within 1e-3 relative of the patch, edge height
<= 0.5 nm and edge angle <= 0.02 rad, and the windowed force-balance residual <= 2e-2 of the
force scale. The residual is judged only for smooth data (estimated noise <= SMOOTH_NM) whose
points resolve the coat edge; otherwise curvature-based numbers are reported as indicative.
Otherwise "far off", with the criteria that failed.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Optional

import numpy as np

from .report import CheckError
from ..model import energy

SMOOTH_NM = 1e-6   # below this estimated noise the data count as smooth (see Meridian)
FIT_NM = 1e-4      # a least-squares fit of smooth data must pass this close to every point
WINDOW_NM = 5.0    # width of the windows of the force-balance residual
EXTERNAL_THRESHOLDS = {"distance_max_nm": 0.5, "area_rel": 1e-3, "edge_height_nm": 0.5,
                       "edge_angle_rad": 0.02, "force_balance_rel": 2e-2,
                       "noise_for_residual_nm": SMOOTH_NM}
METHOD = ("quintic splines r(t), z(t) in arc length, mirrored through the pole: least squares "
          f"(knots every 3rd/2nd point, or interpolation, within {FIT_NM:g} nm) for noise <= "
          f"{SMOOTH_NM:g} nm, else FITPACK smoothing with n sigma^2; material area by quadrature; "
          "tension from the tangential equation and the natural edge value; force balance "
          f"averaged over {WINDOW_NM:g} nm cos^2 windows (moment term by parts)")


def read_meridian_csv(path):
    """(r, z, note): a meridian in nm, pole first. Accepts a header naming r_nm and z_nm (or r
    and z), or two unlabelled columns; comma, semicolon, tab or space separated; '#' comments."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise CheckError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckError(f"{p}: cannot read it ({exc})") from None
    lines = [ln.split("#", 1)[0].strip() for ln in text.splitlines()]
    lines = [ln for ln in lines if ln]
    if not lines:
        raise CheckError(f"{p}: empty file; expected columns r_nm,z_nm")

    def split(ln):
        for sep in (",", ";", "\t"):
            if sep in ln:
                return [t.strip() for t in ln.split(sep)]
        return ln.split()

    def numeric(tokens):
        try:
            [float(t) for t in tokens]
            return True
        except ValueError:
            return False

    head = split(lines[0])
    cols = (0, 1)
    body = lines
    if not numeric(head):
        names = [h.strip().strip('"').lower() for h in head]
        body = lines[1:]
        pick = []
        for want in (("r_nm", "r"), ("z_nm", "z")):
            found = [i for i, n in enumerate(names) if n in want]
            if found:
                pick.append(found[0])
        if len(names) < 2:
            raise CheckError(f"{p}: expected two columns r_nm,z_nm (nm), found {len(names)} column(s)")
        if len(pick) == 2:
            cols = tuple(pick)
        elif len(names) == 2:
            cols = (0, 1)
        else:
            raise CheckError(f"{p}: header {head!r} has no r_nm and z_nm columns")
    rows = [split(ln) for ln in body]
    ncol = min((len(t) for t in rows), default=0)
    if ncol < 2 or ncol <= max(cols):
        raise CheckError(f"{p}: expected two columns r_nm,z_nm (nm), found {ncol} column(s)")
    if numeric(head) and ncol > 2:
        raise CheckError(f"{p}: {ncol} unlabelled columns; give two, or a header naming r_nm and z_nm")
    try:
        data = np.array([[float(t[cols[0]]), float(t[cols[1]])] for t in rows])
    except ValueError as exc:
        raise CheckError(f"{p}: not a number ({exc})") from None
    if len(data) < 10:
        raise CheckError(f"{p}: {len(data)} points; need at least 10 along the meridian")
    if not np.all(np.isfinite(data)):
        raise CheckError(f"{p}: non-finite values")
    r, z = data[:, 0], data[:, 1]
    scale = float(np.max(np.abs(r)))
    if np.min(r) < -1e-9 * scale:
        raise CheckError(f"{p}: negative radius {np.min(r):g} nm; give r >= 0 (half a meridian)")
    note = "pole first"
    if r[-1] < r[0]:
        r, z = r[::-1].copy(), z[::-1].copy()
        note = "edge first (reversed)"
    if r[0] > 0.02 * scale and r[0] > 1.0:
        raise CheckError(f"{p}: neither end is on the axis (r = {r[0]:g} and {r[-1]:g} nm); the meridian "
                         f"must run from the pole (r = 0) to the patch edge")
    keep = np.concatenate([[True], np.hypot(np.diff(r), np.diff(z)) > 1e-12 * scale])
    r, z = r[keep], z[keep]
    if r[0] > 1e-9 * scale:
        # the pole itself, by symmetry: z = z0 + b r^2 fitted to the first points
        n = min(5, len(r))
        A = np.vstack([np.ones(n), r[:n] ** 2]).T
        z0 = float(np.linalg.lstsq(A, z[:n], rcond=None)[0][0])
        r, z = np.concatenate([[0.0], r]), np.concatenate([[z0], z])
        note += "; pole point added"
    r[0] = 0.0
    return r, z, note


def normal_noise(r, z) -> float:
    """Noise normal to the curve (nm): residuals of degree-4 least-squares fits of the normal
    offset against the tangential coordinate in 9-point windows, each in the frame of its chord
    (tangential jitter does not count; a smooth curve gives ~0), median over the windows."""
    w, deg = 9, 4
    CHI2_MEDIAN_4 = 3.356694       # median of chi^2 with w - deg - 1 = 4 degrees of freedom
    n = len(r)
    if n < w + 2:
        return 0.0
    out = []
    for i in range(n - w + 1):
        pr, pz = r[i:i + w] - r[i], z[i:i + w] - z[i]
        L = math.hypot(pr[-1], pz[-1])
        if L == 0:
            continue
        ct, st = pr[-1] / L, pz[-1] / L
        u, v = pr * ct + pz * st, -pr * st + pz * ct
        V = np.vander((u - u.mean()) / (np.ptp(u) or 1.0), deg + 1)
        res = v - V @ np.linalg.lstsq(V, v, rcond=None)[0]
        out.append(np.sum(res * res))
    return float(math.sqrt(np.median(out) / CHI2_MEDIAN_4)) if out else 0.0


class Meridian:
    """A meridian (r, z in nm, pole first) as parametric quintic splines r(t), z(t).

    Method: quintic B-splines in an arc-length parameter t, fitted to the data mirrored through
    the pole ((-r, z) at -t), which makes r odd and z even: psi(0) = 0 and a regular curvature
    at the pole. Quintic because psi needs one derivative, the curvature two, dH/ds three.
    - Smooth data (estimated normal noise, normal_noise, <= SMOOTH_NM = 1e-6 nm: solver output
      written with enough digits): a least-squares quintic spline with a knot at every third
      point, or every second, or the interpolant, whichever is the first to pass within
      FIT_NM = 1e-4 nm of every point. Interpolating casmem's points is worse than the
      least-squares fit: the NLP's position errors at its clustered coat-edge nodes (~4e-6 nm
      at 120 intervals, the size of its z(0) error against the BVP) turn into curvature wiggles
      (force-balance residual 1.2e-2 against 7e-4).
    - Noisy data: FITPACK quintic smoothing splines (UnivariateSpline, k = 5) with smoothing
      factor n sigma^2. t starts as the chord length; each point is then projected onto the
      fitted curve and t recomputed as the curve's arc length there (a chord length accumulates
      the noise as a random walk, which the fit would follow), and the fit repeated.
    """

    def __init__(self, r, z, noise: Optional[float] = None, passes: int = 2):
        from scipy.interpolate import UnivariateSpline, make_interp_spline, make_lsq_spline
        r, z = np.asarray(r, float), np.asarray(z, float)
        self.noise = normal_noise(r, z) if noise is None else float(noise)
        t = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(r), np.diff(z)))])
        sig = self.noise
        smooth = sig <= SMOOTH_NM
        for it in range(1 if smooth else passes):
            T = np.concatenate([-t[:0:-1], t])
            R = np.concatenate([-r[:0:-1], r])
            Z = np.concatenate([z[:0:-1], z])
            if smooth:
                for every in (3, 2, 1):       # the coarsest knots that still fit the points
                    if every == 1:
                        self.r, self.z = make_interp_spline(T, R, k=5), make_interp_spline(T, Z, k=5)
                        break
                    inner = t[every::every]
                    inner = inner[inner < t[-1] - 1e-9 * t[-1]]
                    knots = np.concatenate([[T[0]] * 6, -inner[::-1], inner, [T[-1]] * 6])
                    self.r = make_lsq_spline(T, R, knots, k=5)
                    self.z = make_lsq_spline(T, Z, knots, k=5)
                    if np.max(np.hypot(self.r(t) - r, self.z(t) - z)) <= FIT_NM:
                        break
                break
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")        # FITPACK's "s too small": it interpolates
                self.r = UnivariateSpline(T, R, k=5, s=len(T) * sig ** 2)
                self.z = UnivariateSpline(T, Z, k=5, s=len(T) * sig ** 2)
            if it == passes - 1:
                break
            t = self._reparametrize(t, r, z)
            keep = np.concatenate([[True], np.diff(t) > 1e-9 * t[-1]])
            t, r, z = t[keep], r[keep], z[keep]
        self.t = t
        self.T = float(t[-1])
        self._d = [[s.derivative(i) if i else s for i in range(4)] for s in (self.r, self.z)]
        self.fit_max_nm = float(np.max(np.hypot(self.r(t) - r, self.z(t) - z)))

    def _reparametrize(self, t, r, z):
        tn = t.copy()
        dr, dz = self.r.derivative(1), self.z.derivative(1)
        d2r, d2z = self.r.derivative(2), self.z.derivative(2)
        for _ in range(3):       # Newton on the foot point of each data point
            er, ez = self.r(tn) - r, self.z(tn) - z
            g = er * dr(tn) + ez * dz(tn)
            hh = dr(tn) ** 2 + dz(tn) ** 2 + er * d2r(tn) + ez * d2z(tn)
            tn = tn - g / np.where(np.abs(hh) > 1e-12, hh, 1e-12)
        tn[0] = 0.0
        tn = np.maximum.accumulate(np.clip(tn, 0.0, None))
        gq, wq = np.polynomial.legendre.leggauss(6)
        a, b = tn[:-1], tn[1:]
        tq = ((a + b) / 2)[:, None] + ((b - a) / 2)[:, None] * gq
        sp = np.hypot(dr(tq), dz(tq))
        return np.concatenate([[0.0], np.cumsum((b - a) / 2 * (sp @ wq))])

    def geometry(self, t):
        """dict of r, z, speed v = |dc/dt|, psi, kappa = dpsi/ds, dkappa = d kappa/ds at sorted t."""
        t = np.asarray(t, float)
        r = [f(t) for f in self._d[0]]
        z = [f(t) for f in self._d[1]]
        v = np.hypot(r[1], z[1])
        cross = r[1] * z[2] - z[1] * r[2]
        kappa = cross / v ** 3
        dkappa = ((r[1] * z[3] - z[1] * r[3]) / v ** 3
                  - 3.0 * cross * (r[1] * r[2] + z[1] * z[2]) / v ** 5) / v
        psi = np.unwrap(np.arctan2(z[1], r[1]))
        return dict(r=r[0], z=z[0], v=v, psi=psi, kappa=kappa, dkappa=dkappa)

    def samples(self, n: int = 20000):
        """(r, z) at n points evenly spaced in t (~ arc length)."""
        t = np.linspace(0.0, self.T, n)
        return self.r(t), self.z(t)


def _mean_curvature(g):
    """H = (dpsi/ds + sin psi / r) / 2 (1/nm); at the pole, kappa."""
    r = g["r"]
    safe = np.where(np.abs(r) > 1e-9, r, 1.0)
    return np.where(np.abs(r) > 1e-9, 0.5 * (g["kappa"] + np.sin(g["psi"]) / safe), g["kappa"])


def meridian_report(m: Meridian, scene) -> dict:
    """Energies (kBT), geometry and the force-balance residual of a meridian in `scene`.

    The material area a(t) = int 2 pi r ds is the antiderivative of a quintic interpolant of
    its density on a dense grid (the data parameters, each interval cut in 4, plus 400 points
    across the coat edge, where C(a) changes over 1/gamma); integrals use 5-point Gauss-Legendre
    on that grid. The tension field follows from the tangential equation
    d lambda / da = 2 k (H - C) dC/da - dk/da (H - C)^2, integrated from the edge value
    lambda0 + k (H^2 - C^2) (natural condition, casmem's).
    """
    from scipy.interpolate import make_interp_spline
    dim = scene.dimensionless()
    R0 = dim.R0
    unit = 2.0 * math.pi * R0 ** 2            # area per unit alpha (nm^2)

    def area_antiderivative(tt):
        """(the antiderivative, the geometry at tt)."""
        g = m.geometry(tt)
        return make_interp_spline(tt, 2.0 * math.pi * g["r"] * g["v"], k=5).antiderivative(), g

    tt = np.unique(np.concatenate([m.t, (m.t[:-1, None] + np.diff(m.t)[:, None] * np.linspace(0, 1, 5)[None, 1:-1]).ravel()]))
    A, gd = area_antiderivative(tt)
    a_tt = A(tt) / unit
    band = dim.alpha0 + np.linspace(-15.0, 15.0, 400) / dim.gamma
    band = band[(band > a_tt[0]) & (band < a_tt[-1])]
    if band.size:
        tt = np.unique(np.concatenate([tt, np.interp(band, a_tt, tt)]))
        tt = tt[np.concatenate([[True], np.diff(tt) > 1e-12 * m.T])]
        A, gd = area_antiderivative(tt)
    gq, wq = np.polynomial.legendre.leggauss(5)
    lo, hi = tt[:-1], tt[1:]
    tq = (((lo + hi) / 2)[:, None] + ((hi - lo) / 2)[:, None] * gq).ravel()
    wt = (((hi - lo) / 2)[:, None] * wq).ravel()
    g = m.geometry(tq)
    H = _mean_curvature(g)
    aq = A(tq) / unit
    dalpha = g["r"] * g["v"] * wt / R0 ** 2          # dA / (2 pi R0^2)
    area = float(A(m.T))
    edge = m.geometry(np.array([m.T]))
    r_edge = float(edge["r"][0])
    c, kk = dim.c(aq), dim.k(aq)
    e = energy.totals(
        float(np.sum(energy.helfrich_density(kk, H * R0, c) * dalpha)),
        float(np.sum(energy.bending_h2_density(kk, H * R0) * dalpha)),
        energy.tension_work(dim.lam0, area / unit, r_edge / R0),
        dim.pressure * float(np.sum(energy.volume_density(g["r"] / R0, np.sin(g["psi"])) * dalpha)))
    e = {k: float(energy.to_kBT(v, dim, scene.kbt)) for k, v in e.items()}
    out = dict(
        area_nm2=area, edge_radius_nm=r_edge, edge_height_nm=float(edge["z"][0]),
        edge_angle_rad=float(edge["psi"][0]),
        H0_per_nm=float(m.geometry(np.array([0.0]))["kappa"][0]), z0_nm=float(m.z(0.0)),
        **{f"energy_{k}_kBT": v for k, v in e.items()})
    # --- force balance (dimensionless: lengths R0, rigidities k_bare, tension k_bare / R0^2)
    ad = A(tt) / unit            # gd: the geometry at tt, from area_antiderivative
    hd = _mean_curvature(gd) * R0
    cd, kd = dim.c(ad), dim.k(ad)
    # d lambda / dt (t in nm) = (d lambda / d alpha)(d alpha / dt), d alpha / dt = r v / R0^2
    dlam_dt = (2.0 * kd * (hd - cd) * dim.dc(ad) - dim.dk(ad) * (hd - cd) ** 2) * gd["r"] * gd["v"] / R0 ** 2
    Lam = make_interp_spline(tt, dlam_dt, k=5).antiderivative()
    lam_edge = dim.lam0 + kd[-1] * (hd[-1] ** 2 - cd[-1] ** 2)

    def fields(t, g=None, a=None, H=None):
        """The fields at t; g = m.geometry(t), a = A(t) / unit, H = _mean_curvature(g) if held."""
        if g is None:
            g, a = m.geometry(t), A(t) / unit
            H = _mean_curvature(g)
        return dict(v=g["v"], x=g["r"] / R0, psi=g["psi"], kap=g["kappa"] * R0,
                    h=H * R0, c=dim.c(a), k=dim.k(a),
                    lam=lam_edge - (Lam(m.T) - Lam(t)))

    out.update(weak_force_balance(fields, m.T, R0, dim.pressure, fields(tq, g, aq, H)))
    # does the sampling resolve the coat edge (C changes over 1/gamma of alpha there)?
    a_data = A(m.t) / unit
    out["coat_edge_width_nm"] = out["coat_edge_spacing_nm"] = ""
    if dim.c0 != 0.0 or dim.k_ratio != 1.0:
        r_c = float(np.interp(dim.alpha0, a_data, m.r(m.t)))
        out["coat_edge_width_nm"] = R0 ** 2 / (dim.gamma * max(r_c, 1e-9))   # ds = R0^2 dalpha / r
        # the widest gap between data points within 3/gamma of alpha0 (and their neighbours),
        # or around alpha0 if no point falls there
        inside = np.nonzero(np.abs(a_data - dim.alpha0) < 3.0 / dim.gamma)[0]
        if inside.size:
            lo_i, hi_i = max(inside.min() - 1, 0), min(inside.max() + 1, len(m.t) - 1)
        else:
            near = np.searchsorted(m.t, np.interp(dim.alpha0, a_data, m.t))
            lo_i, hi_i = max(near - 1, 0), min(near, len(m.t) - 1)
        out["coat_edge_spacing_nm"] = float(np.max(np.diff(m.t[lo_i:hi_i + 1]))) if hi_i > lo_i else float("inf")
    return out


def _force_terms(f, pressure):
    """(moment M = k (h - c), the non-moment part of F, the sum of its terms' magnitudes)."""
    sp = np.sin(f["psi"])
    hc = f["h"] - f["c"]
    a1 = f["x"] * sp * (f["lam"] + f["k"] * hc ** 2)
    a2 = f["k"] * hc * sp * (2.0 * f["x"] * f["h"] - sp)
    a3 = 0.5 * pressure * f["x"] ** 2
    return f["k"] * hc, -a1 + a2 - a3, np.abs(a1) + np.abs(a2) + np.abs(a3)


def weak_force_balance(fields, T, R0, pressure, dense, width=WINDOW_NM, npts=48) -> dict:
    """The vertical force balance F (casmem.bvp.first_integral_residual) averaged over windows.

    F = L cos psi + rest with L = x d[k (h - c)]/ds~ (s~ = s / R0): pointwise it needs the third
    derivative of the curve, which a reconstruction cannot give near the coat edge (there
    dH/ds ~ dC/ds, each ~100x L). Tested against phi = cos^2 windows of `width` nm (in the
    parameter t ~ arc length), the L term integrates by parts,
        int L cos psi phi ds~ = -int k (h - c) d(x cos psi phi)/ds~ ds~,
        d(x cos psi phi)/ds~ = (cos^2 psi - x sin psi psi') phi + x cos psi dphi/ds~,
    so only the curvature is needed. Windows every width/4, each integrated by its own
    npts-point Gauss-Legendre rule (its support is where phi is smooth); each average
    int F phi ds / int phi ds is divided by the force scale, max over `dense` (fields at many
    points) of |x sin psi (lam + k (h - c)^2)| + |k (h - c) sin psi (2 x h - sin psi)| + |p x^2/2|.
    fields(t) -> dict of v = ds/dt, x, psi, kap = dpsi/ds~, h, c, k, lam (dimensionless).
    """
    scale = float(np.max(_force_terms(dense, pressure)[2]))
    centers = np.arange(0.5 * width, T - 0.5 * width + 1e-9, 0.25 * width)
    if centers.size == 0 or scale <= 0:
        return dict(force_balance_max_rel=0.0, force_balance_rms_rel=0.0, force_balance_worst_at_nm=0.0)
    g, wg = np.polynomial.legendre.leggauss(npts)
    t = (centers[:, None] + 0.5 * width * g[None, :]).ravel()
    f = fields(t)
    M, rest, _ = _force_terms(f, pressure)
    u = np.pi * 0.5 * np.tile(g, centers.size)             # (t - tc) pi / width
    phi = np.cos(u) ** 2
    dphi = -np.sin(2.0 * u) * np.pi / width * R0 / f["v"]    # d phi / ds~
    cp, sp = np.cos(f["psi"]), np.sin(f["psi"])
    dG = (cp ** 2 - f["x"] * sp * f["kap"]) * phi + f["x"] * cp * dphi
    ds = np.tile(wg, centers.size) * f["v"]                  # the common factor width/(2 R0) cancels
    num = (ds * (-M * dG + rest * phi)).reshape(centers.size, npts).sum(axis=1)
    den = (ds * phi).reshape(centers.size, npts).sum(axis=1)
    rel = np.abs(num / den) / scale
    return dict(force_balance_max_rel=float(np.max(rel)), force_balance_rms_rel=float(np.sqrt(np.mean(rel ** 2))),
                force_balance_worst_at_nm=float(centers[int(np.argmax(rel))]))


def _point_polyline_distance(px, py, qx, qy):
    """Distance from points p to the polyline q (dense): nearest vertex, then its two segments."""
    from scipy.spatial import cKDTree
    tree = cKDTree(np.c_[qx, qy])
    _, j = tree.query(np.c_[px, py])
    best = np.hypot(px - qx[j], py - qy[j])
    for j0 in (j - 1, j):
        j0 = np.clip(j0, 0, len(qx) - 2)
        ax, ay = qx[j0], qy[j0]
        bx, by = qx[j0 + 1], qy[j0 + 1]
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        u = np.clip(((px - ax) * dx + (py - ay) * dy) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
        best = np.minimum(best, np.hypot(px - ax - u * dx, py - ay - u * dy))
    return best


def meridian_distance(a: Meridian, b: Meridian) -> tuple:
    """(max, rms) normal distance in nm between two meridians: max over both directions
    (symmetric), rms of a's points (evenly spaced in arc length) to b."""
    ar, az = a.samples()
    br, bz = b.samples()
    dab = _point_polyline_distance(ar, az, br, bz)
    dba = _point_polyline_distance(br, bz, ar, az)
    return float(max(dab.max(), dba.max())), float(np.sqrt(np.mean(dab ** 2)))


EXTERNAL_COLUMNS = [
    "source", "points", "orientation", "noise_nm", "fit_max_nm", "verdict", "reasons",
    "area_nm2", "patch_area_nm2", "area_rel", "edge_radius_nm", "edge_height_nm", "edge_angle_rad",
    "H0_per_nm", "z0_nm", "energy_helfrich_kBT", "energy_tension_kBT", "energy_pressure_kBT",
    "energy_total_kBT", "energy_bending_H2_kBT", "coat_edge_width_nm", "coat_edge_spacing_nm",
    "force_balance_max_rel", "force_balance_rms_rel",
    "force_balance_worst_at_nm", "casmem_status", "casmem_H0_per_nm", "casmem_z0_nm", "casmem_energy_helfrich_kBT",
    "casmem_energy_total_kBT", "casmem_force_balance_max_rel",
    "dH0_rel", "dz0_nm", "dE_helfrich_rel", "dE_total_rel", "distance_max_nm", "distance_rms_nm",
]


def external_check(path, scene, solution, casmem_message="", noise=None, data=None) -> dict:
    """The external meridian in `path` against `scene` and casmem's `solution` of it (None if
    casmem has none: then only the scene's own criteria are judged). data: read_meridian_csv(path)
    if the caller has already read it."""
    r, z, note = read_meridian_csv(path) if data is None else data
    m = Meridian(r, z, noise=noise)
    rep = meridian_report(m, scene)
    patch = math.pi * scene.get("membrane.patch_radius") ** 2
    row = {k: "" for k in EXTERNAL_COLUMNS}
    row.update(rep, source=str(path), points=len(r), orientation=note, noise_nm=m.noise, fit_max_nm=m.fit_max_nm,
               patch_area_nm2=patch, area_rel=rep["area_nm2"] / patch - 1.0)
    th = EXTERNAL_THRESHOLDS
    bad = []
    if abs(row["area_rel"]) > th["area_rel"]:
        bad.append(f"area {rep['area_nm2']:.6g} nm^2 differs from the patch's {patch:.6g} by "
                   f"{row['area_rel']:+.1e} (> {th['area_rel']:g})")
    if abs(rep["edge_height_nm"]) > th["edge_height_nm"]:
        bad.append(f"edge height {rep['edge_height_nm']:.3g} nm (> {th['edge_height_nm']:g}; z = 0 at the edge)")
    if abs(rep["edge_angle_rad"]) > th["edge_angle_rad"]:
        bad.append(f"edge angle {rep['edge_angle_rad']:.3g} rad (> {th['edge_angle_rad']:g}; psi = 0 at the edge)")
    judged = m.noise <= th["noise_for_residual_nm"]
    if not judged:
        row["reasons"] = (f"noise {m.noise:.2g} nm > {th['noise_for_residual_nm']:g}: curvature-based "
                          f"numbers (energies, residual) are indicative only and not judged. ")
    elif rep["coat_edge_spacing_nm"] != "" and rep["coat_edge_spacing_nm"] > rep["coat_edge_width_nm"]:
        judged = False
        row["reasons"] = (f"the points are {rep['coat_edge_spacing_nm']:.2g} nm apart at the coat edge, where "
                          f"C changes over {rep['coat_edge_width_nm']:.2g} nm: curvature-based numbers "
                          f"(energies, residual) are indicative only and not judged. ")
    if judged and rep["force_balance_max_rel"] > th["force_balance_rel"]:
        bad.append(f"force-balance residual {rep['force_balance_max_rel']:.2g} of the force scale "
                   f"(> {th['force_balance_rel']:g}, worst {rep['force_balance_worst_at_nm']:.3g} nm "
                   f"from the pole): not an equilibrium of this scene")
    if solution is not None:
        dim = scene.dimensionless()
        R0, e_unit = dim.R0, dim.energy_unit_pN_nm / scene.kbt
        ref = Meridian(solution.x * R0, solution.y * R0)      # the same reconstruction
        ref_rep = meridian_report(ref, scene)
        dmax, drms = meridian_distance(m, ref)
        E = solution.energies
        row.update(casmem_status=solution.status, casmem_H0_per_nm=solution.tip_curvature / R0,
                   casmem_z0_nm=solution.tip_height * R0,
                   casmem_energy_helfrich_kBT=E["helfrich"] * e_unit,
                   casmem_energy_total_kBT=E["total"] * e_unit,
                   casmem_force_balance_max_rel=ref_rep["force_balance_max_rel"],
                   dH0_rel=rep["H0_per_nm"] / (solution.tip_curvature / R0) - 1.0,
                   dz0_nm=rep["z0_nm"] - solution.tip_height * R0,
                   dE_helfrich_rel=rep["energy_helfrich_kBT"] / (E["helfrich"] * e_unit) - 1.0,
                   dE_total_rel=rep["energy_total_kBT"] / (E["total"] * e_unit) - 1.0,
                   distance_max_nm=dmax, distance_rms_nm=drms)
        if dmax > th["distance_max_nm"]:
            bad.append(f"max normal distance to casmem's meridian {dmax:.3g} nm (> {th['distance_max_nm']:g})")
    else:
        row["casmem_status"] = "none"
        row["reasons"] += f"no casmem solution to compare with ({casmem_message}). "
    row["verdict"] = "far off" if bad else "consistent"
    row["reasons"] = (row["reasons"] + "; ".join(bad)).strip()
    return row


def format_external(row) -> str:
    def f(key, fmt="{:.6g}", unit=""):
        v = row.get(key, "")
        return "-" if v == "" else (fmt.format(v) if not isinstance(v, str) else v) + unit
    lines = [
        f"external meridian {row['source']}: {row['points']} points, {row['orientation']}, "
        f"noise ~{row['noise_nm']:.2g} nm",
        f"  area        {f('area_nm2')} nm^2 (patch {f('patch_area_nm2')}, {f('area_rel', '{:+.2e}')} relative)",
        f"  edge        r {f('edge_radius_nm')} nm, z {f('edge_height_nm', '{:.3g}')} nm, psi {f('edge_angle_rad', '{:.3g}')} rad",
        f"  pole        H(0) {f('H0_per_nm')} 1/nm (casmem {f('casmem_H0_per_nm')}, {f('dH0_rel', '{:+.2e}')}), "
        f"z(0) {f('z0_nm')} nm (casmem {f('casmem_z0_nm')}, {f('dz0_nm', '{:+.3g}')} nm)",
        f"  energy kBT  helfrich {f('energy_helfrich_kBT')}, tension {f('energy_tension_kBT')}, "
        f"pressure {f('energy_pressure_kBT')}, total {f('energy_total_kBT')}, int kH^2 dA {f('energy_bending_H2_kBT')}",
        f"  vs casmem   helfrich {f('casmem_energy_helfrich_kBT')} ({f('dE_helfrich_rel', '{:+.2e}')}), "
        f"total {f('casmem_energy_total_kBT')} ({f('dE_total_rel', '{:+.2e}')})",
        f"  distance    max {f('distance_max_nm', '{:.3g}')} nm, rms {f('distance_rms_nm', '{:.3g}')} nm (normal, to casmem's meridian)",
        f"  residual    force balance max {f('force_balance_max_rel', '{:.2e}')}, rms {f('force_balance_rms_rel', '{:.2e}')} "
        f"of the force scale ({WINDOW_NM:g} nm windows; casmem's meridian, same reconstruction: "
        f"{f('casmem_force_balance_max_rel', '{:.2e}')})",
        f"  verdict     {row['verdict'].upper()}" + (f": {row['reasons']}" if row["reasons"] else ""),
    ]
    return "\n".join(lines)
