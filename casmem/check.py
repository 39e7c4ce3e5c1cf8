"""`casmem check`: casmem's solutions against the shape equations, and external meridians
against casmem.

1. Solutions (of a run directory, or of a config solved here) are re-solved with the paper's
   shape equations (casmem.bvp, scipy solve_bvp) warm-started from each one; the row reports the
   NLP - BVP differences (H(0), z(0), edge radius, energies, the tension field) and the vertical
   force-balance (first-integral) residual of the NLP solution itself. The NLP's own edge
   condition is the natural one, lambda(edge) = lambda0 + k H_edge^2 (casmem.bvp docstring), so
   the verdict compares with the natural-edge BVP; `--edge both` adds the natural - paper gap.
2. An external meridian (CSV of r, z in nm) is rebuilt as a smooth curve and scored for the
   scene: its energy with casmem's conventions, its force-balance residual, whether its area and
   edge fit the scene, and its distance to casmem's solution of the same scene.

Thresholds (documented in README.md, written into check.json):
- NLP vs BVP "consistent": |dH(0)| <= 1e-5 relative, |dz(0)| <= 1e-3 nm, helfrich and total
  energies within 1e-5 relative, tension field within 1e-3 lambda0. The NLP's discretization
  error at the default mesh is ~1e-9 (README), so a row beyond these is a real disagreement
  (a mesh too coarse for the shape, or a bug), not noise.
- External "consistent": max normal distance to casmem's meridian <= 0.5 nm, area within 1e-3
  relative of the patch, edge height <= 0.5 nm and edge angle <= 0.02 rad, and the windowed
  force-balance residual <= 2e-2 of the force scale. The residual is judged only for smooth data
  (estimated noise <= SMOOTH_NM) whose points resolve the coat edge; otherwise curvature-based
  numbers are reported as indicative. Otherwise "far off", with the criteria that failed.

A BVP failure is a row (status and a message saying what to try), never an exception.
"""
from __future__ import annotations

import csv
import io
import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

BVP_TOL = 1e-8
BVP_MAX_NODES = 50000          # a failing solve_bvp stops after ~3 s instead of ~30 s
BVP_THRESHOLDS = {"H0_rel": 1e-5, "z0_nm": 1e-3, "energy_rel": 1e-5, "tension_rel_lam0": 1e-3}
SMOOTH_NM = 1e-6   # below this estimated noise the data count as smooth (see Meridian)
FIT_NM = 1e-4      # a least-squares fit of smooth data must pass this close to every point
EXTERNAL_THRESHOLDS = {"distance_max_nm": 0.5, "area_rel": 1e-3, "edge_height_nm": 0.5,
                       "edge_angle_rad": 0.02, "force_balance_rel": 2e-2,
                       "noise_for_residual_nm": SMOOTH_NM}
FI_AWAY = 5.0       # "away from the coat edge": |alpha - alpha0| > FI_AWAY / gamma
WINDOW_NM = 5.0     # width of the windows of the external force-balance residual


class CheckError(ValueError):
    """Bad input to casmem check: the message says what is wrong (the CLI exits with 2)."""


@dataclass
class Item:
    """One solution to check: its scene, and the Solution or why there is none."""
    step: int
    value: Optional[float]
    scene: object
    solution: object = None
    note: str = ""


# ============================================================================ sources
def is_run_dir(path) -> bool:
    p = Path(path)
    return p.is_dir() and ((p / "run.json").exists() or (p / "checkpoints").is_dir())


def _scene_at(base, value):
    par = base.get("scan.parameter")
    if par is None or value is None:
        return base
    return base.with_value(par, value)


def load_run(run_dir):
    """(run.json dict, base Scene, {step: checkpoint path}) of a run directory."""
    from .scene import Scene
    d = Path(run_dir)
    path = d / "run.json"
    if not path.exists():
        raise CheckError(f"{d}: no run.json; pass a run directory written by `casmem run` or a config file")
    try:
        meta = json.loads(path.read_text())
        base = Scene(meta["config"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CheckError(f"{path}: cannot read the run's config ({exc})") from None
    ckpts = {}
    for p in sorted((d / "checkpoints").glob("step_*.npz")):
        try:
            ckpts[int(p.stem.split("_")[1])] = p
        except (IndexError, ValueError):
            continue
    if not ckpts:
        raise CheckError(f"{d}: no checkpoints/step_*.npz to rebuild the solutions from; "
                         f"re-run it with `casmem run`, or check its config instead")
    return meta, base, ckpts


def parse_steps(text: Optional[str]) -> Optional[list]:
    if text is None:
        return None
    try:
        steps = [int(t) for t in text.replace(" ", "").split(",") if t]
    except ValueError:
        raise CheckError(f"--steps {text!r}: expected step numbers separated by commas, e.g. 0,10,20") from None
    if not steps or min(steps) < 0:
        raise CheckError(f"--steps {text!r}: expected step numbers >= 0")
    return steps


def select_steps(available: list, steps: Optional[list], every: Optional[int]) -> list:
    """--steps (those, each must exist), --every N (0, N, 2N, ... and the last), or by default
    all steps up to 12, else about 10 evenly spaced ones (first and last included)."""
    available = sorted(available)
    if steps is not None:
        missing = [s for s in steps if s not in available]
        if missing:
            raise CheckError(f"--steps: no step {', '.join(map(str, missing))}; this run has steps "
                             f"{available[0]}..{available[-1]} ({len(available)} with a checkpoint)")
        return sorted(set(steps))
    if every is not None:
        if every < 1:
            raise CheckError(f"--every {every}: expected a positive integer")
        pick = [s for s in available if s % every == 0]
    elif len(available) <= 12:
        pick = list(available)
    else:
        idx = np.unique(np.round(np.linspace(0, len(available) - 1, 10)).astype(int))
        pick = [available[i] for i in idx]
    if available[-1] not in pick:
        pick.append(available[-1])
    return pick


def rebuild(base, path) -> Item:
    """A checkpoint's Solution: the stored one (step records), else re-solved from its warm
    start (the older warm-start files: converges in one IPOPT iteration, H(0) unchanged to 1e-14)."""
    from . import outputs
    step = int(Path(path).stem.split("_")[1])
    try:
        with np.load(path, allow_pickle=False) as z:
            files = set(z.files)
            value = float(z["scan_value"]) if "scan_value" in files else float("nan")
            warm = {k: np.array(z[k]) for k in ("w", "lam_g", "lam_x", "alpha_nodes") if k in files}
    except Exception as exc:     # a damaged file: a row, not a crash
        return Item(step, None, base, None, f"unreadable checkpoint {Path(path).name}: {exc}")
    value = None if not math.isfinite(value) else value
    scene = _scene_at(base, value)
    reader = getattr(outputs, "read_checkpoint", None)
    if "record" in files and reader is not None:
        rec = reader(Path(path))
        if rec is not None:
            sol = rec["solution"]
            if not sol.converged:
                return Item(step, value, scene, None, f"the step failed in the run: {sol.message}")
            return Item(step, value, scene, sol)
    if len(warm) < 4:
        return Item(step, value, scene, None, f"{Path(path).name} holds no solution (w, lam_g, lam_x, alpha_nodes)")
    from .solver import problem_for
    if scene.get("load.type") is not None:
        return Item(step, value, scene, None, "loaded scenes are not rebuilt from old checkpoints")
    prob = problem_for(scene.structure(), scene.ipopt_options())
    p = prob.parameters(scene.dimensionless(), warm["alpha_nodes"])
    sol = prob.solve(p, warm["w"], warm["lam_g"], warm["lam_x"])
    if not sol.converged:
        return Item(step, value, scene, None, f"re-solving the checkpoint failed: {sol.message}")
    return Item(step, value, scene, sol)


def items_from_config(scene, steps=None, every=None, progress=False) -> list:
    """Run the scene (its whole scan, in memory) and pick the steps to check."""
    from .continuation import Continuation
    cont = Continuation(scene, progress=progress).run()
    by_step = {k: st for k, st in enumerate(cont.steps)}
    pick = select_steps(list(by_step), steps, every)
    out = []
    for k in pick:
        st = by_step[k]
        sol = st.solution
        out.append(Item(k, st.value, st.scene, sol if sol.converged else None,
                        "" if sol.converged else f"the step failed: {sol.message}"))
    return out


def solution_at(scene, at=None):
    """casmem's solution of `scene` (at scan value `at` if the scene scans): (Solution, message)."""
    from .continuation import Continuation
    from .scene import Scene
    import copy
    par = scene.get("scan.parameter")
    if par is None:
        cfg = scene.cfg
    else:
        if at is None:
            raise CheckError(f"this config scans {par}: say at which value to compare with --at VALUE")
        cfg = copy.deepcopy(scene.cfg)
        a, b, n = scene.get("scan.start"), scene.get("scan.stop"), scene.get("scan.steps")
        frac = 0.0 if b == a else abs((at - a) / (b - a))
        cfg["scan"]["stop"] = float(at)
        cfg["scan"]["steps"] = 1 if at == a else max(2, int(math.ceil(frac * (n - 1))) + 1)
    from . import config as cfgmod
    cfg = cfgmod.resolve(cfg)        # --at is validated like any scan value (ConfigError)
    cont = Continuation(Scene(cfg), progress=False).run()
    last = cont.steps[-1] if cont.steps else None
    if last is None or not last.solution.converged:
        return None, "casmem found no solution: " + (last.solution.message if last else "no step")
    if par is not None and not math.isclose(last.value, at, rel_tol=1e-9, abs_tol=1e-12):
        return None, (f"casmem's continuation ended at {par} = {last.value:.6g} before {at:g}"
                      + (f" ({cont.stopped_by})" if cont.stopped_by else ""))
    return last.solution, ""


# ============================================================================ NLP vs BVP
def bvp_guess(sol) -> dict:
    """A solve_bvp guess from an NLP Solution (alpha strictly increasing; the tension field,
    known at the material nodes, interpolated to the collocation points)."""
    keep = np.concatenate([[True], np.diff(sol.alpha) > 0])
    a = sol.alpha[keep]
    return dict(alpha=a, x=sol.x[keep], y=sol.y[keep], psi=sol.psi[keep], h=sol.h[keep],
                lam=np.interp(a, sol.alpha_nodes[1:], sol.tension))


def first_integral_terms(alpha, x, psi, h, lam, dim, L=None):
    """(F, scale): the vertical force balance F of casmem.bvp.first_integral_residual and the
    force scale, max over the meridian of |x sin psi (lam + k (h - c)^2)|
    + |k (h - c) sin psi (2 x h - sin psi)| + |p x^2 / 2| (what the moment term L cos psi
    balances; |F| / scale is 0 for an equilibrium, ~1 for a shape far from one).
    L by the same finite differences as first_integral_residual unless given."""
    from .bvp import first_integral_residual
    c, k = dim.c(alpha), dim.k(alpha)
    if L is None:
        L = x * x * np.gradient(k * (h - c), alpha, edge_order=2)
    F = first_integral_residual(alpha, x, np.zeros_like(x), psi, h, lam, dim, L=L)
    sp = np.sin(psi)
    terms = (np.abs(x * sp * (lam + k * (h - c) ** 2)) + np.abs(k * (h - c) * sp * (2.0 * x * h - sp))
             + np.abs(0.5 * dim.pressure * x * x))
    return F, float(np.max(terms))


def _rel(a, b):
    return a / b - 1.0 if b != 0 else float("nan")


def _bvp_hint(sol, R0) -> str:
    neck = sol.neck_radius()
    if neck is not None:
        return (f"the bud has a {neck * R0:.3g} nm neck: solve_bvp (in s = sqrt(2 alpha)) loses narrow "
                f"necks (at 0.002 pN/nm it fails on most steps below ~20 nm, and neither --bvp-tol 1e-6 "
                f"nor --bvp-max-nodes 200000 fixed it); check earlier steps")
    return "try --bvp-tol 1e-6 or --bvp-max-nodes 200000"


def _run_bvp(dim, guess, edge, tol, max_nodes):
    from .bvp import solve_shape_bvp
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return solve_shape_bvp(dim, guess, edge=edge, tol=tol, max_nodes=max_nodes), ""
    except Exception as exc:      # a failed check is a row
        return None, f"solve_bvp raised {type(exc).__name__}: {exc}"


RUN_COLUMNS = [
    "step", "scan_value", "edge", "verdict", "bvp_status", "message",
    "H0_nlp_per_nm", "H0_bvp_per_nm", "dH0_rel", "dz0_nm", "dedge_radius_nm",
    "dE_helfrich_rel", "dE_total_rel", "dE_bending_H2_rel",
    "dtension_max_pN_per_nm", "dtension_max_rel_lam0",
    "first_integral_max_rel", "first_integral_away_rel",
    "edge_tension_excess_pN_per_nm", "kH_edge2_pN_per_nm",
    "paper_status", "edge_gap_H0_rel", "edge_gap_z0_nm", "edge_gap_E_total_rel",
    "bvp_nodes", "bvp_seconds",
]


def check_item(item: Item, edge="natural", tol=BVP_TOL, max_nodes=BVP_MAX_NODES) -> dict:
    """One row of the NLP-versus-BVP check (RUN_COLUMNS)."""
    row = {k: "" for k in RUN_COLUMNS}
    row.update(step=item.step, scan_value="" if item.value is None else item.value, edge=edge)
    sol = item.solution
    if sol is None:
        row.update(verdict="unchecked", bvp_status="skipped", message=item.note)
        return row
    scene = item.scene
    if scene.get("load.type") is not None:
        row.update(verdict="unchecked", bvp_status="unsupported",
                   message=f"casmem.bvp has no {scene.get('load.type')} load; check the unloaded scene")
        return row
    dim = scene.dimensionless()
    R0, ten = dim.R0, dim.tension_unit_pN_per_nm
    guess = bvp_guess(sol)
    F, scale = first_integral_terms(guess["alpha"], guess["x"], guess["psi"], guess["h"], guess["lam"], dim)
    away = np.abs(guess["alpha"] - dim.alpha0) > FI_AWAY / dim.gamma
    h_edge = sol.h[-1]
    row.update(H0_nlp_per_nm=sol.tip_curvature / R0,
               first_integral_max_rel=float(np.max(np.abs(F)) / scale),
               first_integral_away_rel=float(np.max(np.abs(F[away])) / scale) if away.any() else "",
               edge_tension_excess_pN_per_nm=(sol.tension[-1] - dim.lam0) * ten,
               kH_edge2_pN_per_nm=dim.k(dim.alpha_max) * h_edge ** 2 * ten)
    primary = "paper" if edge == "paper" else "natural"
    r, err = _run_bvp(dim, guess, primary, tol, max_nodes)
    if r is None or not r.success:
        row.update(verdict="unchecked", bvp_status="error" if r is None else r.status,
                   message=err or f"solve_bvp: {r.message.rstrip('.')} ({r.n_nodes} nodes); {_bvp_hint(sol, R0)}")
        if r is not None:
            row.update(bvp_nodes=r.n_nodes, bvp_seconds=round(r.seconds, 3))
        return row
    e_n, e_b = sol.energies, r.energies
    lam_bvp = r.sol(np.sqrt(2.0 * sol.alpha_nodes[1:]))[5]     # scipy's C1 interpolant, not linear
    dlam = float(np.max(np.abs(sol.tension - lam_bvp)))
    row.update(
        bvp_status=r.status, H0_bvp_per_nm=r.tip_curvature / R0,
        dH0_rel=_rel(sol.tip_curvature, r.tip_curvature),
        dz0_nm=(sol.tip_height - r.tip_height) * R0,
        dedge_radius_nm=(sol.edge_radius - r.edge_radius) * R0,
        dE_helfrich_rel=_rel(e_n["helfrich"], e_b["helfrich"]),
        dE_total_rel=_rel(e_n["total"], e_b["total"]),
        dE_bending_H2_rel=_rel(e_n["bending_H2"], e_b["bending_H2"]),
        dtension_max_pN_per_nm=dlam * ten,
        dtension_max_rel_lam0=dlam / dim.lam0 if dim.lam0 > 0 else "",
        bvp_nodes=r.n_nodes, bvp_seconds=round(r.seconds, 3))
    if edge == "both":
        rp, err = _run_bvp(dim, guess, "paper", tol, max_nodes)
        if rp is None or not rp.success:
            row["paper_status"] = "error" if rp is None else rp.status
        else:
            row.update(paper_status=rp.status,
                       edge_gap_H0_rel=_rel(r.tip_curvature, rp.tip_curvature),
                       edge_gap_z0_nm=(r.tip_height - rp.tip_height) * R0,
                       edge_gap_E_total_rel=_rel(r.energies["total"], rp.energies["total"]))
    if primary == "paper":
        row.update(verdict="", message="casmem has the natural edge condition: these differences "
                                       "are the edge-condition gap (use --edge natural to judge casmem)")
        return row
    th = BVP_THRESHOLDS
    bad = []
    if abs(row["dH0_rel"]) > th["H0_rel"]:
        bad.append(f"|dH(0)| {abs(row['dH0_rel']):.1e} > {th['H0_rel']:g}")
    if abs(row["dz0_nm"]) > th["z0_nm"]:
        bad.append(f"|dz(0)| {abs(row['dz0_nm']):.1e} nm > {th['z0_nm']:g}")
    for key in ("dE_helfrich_rel", "dE_total_rel"):
        if abs(row[key]) > th["energy_rel"]:
            bad.append(f"|{key}| {abs(row[key]):.1e} > {th['energy_rel']:g}")
    if row["dtension_max_rel_lam0"] != "" and row["dtension_max_rel_lam0"] > th["tension_rel_lam0"]:
        bad.append(f"tension field {row['dtension_max_rel_lam0']:.1e} lambda0 > {th['tension_rel_lam0']:g}")
    row.update(verdict="far off" if bad else "consistent",
               message="; ".join(bad) + ("; a finer mesh (mesh.intervals) should close it" if bad else ""))
    return row


# ============================================================================ external meridian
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
    R0, kb = dim.R0, scene.k_bare
    unit = 2.0 * math.pi * R0 ** 2            # area per unit alpha (nm^2)

    def area_antiderivative(tt):
        g = m.geometry(tt)
        return make_interp_spline(tt, 2.0 * math.pi * g["r"] * g["v"], k=5).antiderivative()

    tt = np.unique(np.concatenate([m.t, (m.t[:-1, None] + np.diff(m.t)[:, None] * np.linspace(0, 1, 5)[None, 1:-1]).ravel()]))
    A = area_antiderivative(tt)
    a_tt = A(tt) / unit
    band = dim.alpha0 + np.linspace(-15.0, 15.0, 400) / dim.gamma
    band = band[(band > a_tt[0]) & (band < a_tt[-1])]
    if band.size:
        tt = np.unique(np.concatenate([tt, np.interp(band, a_tt, tt)]))
        tt = tt[np.concatenate([[True], np.diff(tt) > 1e-12 * m.T])]
        A = area_antiderivative(tt)
    gq, wq = np.polynomial.legendre.leggauss(5)
    lo, hi = tt[:-1], tt[1:]
    tq = (((lo + hi) / 2)[:, None] + ((hi - lo) / 2)[:, None] * gq).ravel()
    wt = (((hi - lo) / 2)[:, None] * wq).ravel()
    g = m.geometry(tq)
    H = _mean_curvature(g)
    aq = A(tq) / unit
    C, k = dim.c(aq) / R0, dim.k(aq) * kb
    dA = 2.0 * math.pi * g["r"] * g["v"] * wt
    area = float(A(m.T))
    edge = m.geometry(np.array([m.T]))
    r_edge = float(edge["r"][0])
    helf = float(np.sum(k * (H - C) ** 2 * dA))
    bend = float(np.sum(k * H ** 2 * dA))
    tension = scene.get("membrane.tension") * (area - math.pi * r_edge ** 2)
    volume = float(np.sum(math.pi * g["r"] ** 2 * np.sin(g["psi"]) * g["v"] * wt))
    pressure = scene.get("membrane.pressure") * volume
    kbt = scene.kbt
    out = dict(
        area_nm2=area, edge_radius_nm=r_edge, edge_height_nm=float(edge["z"][0]),
        edge_angle_rad=float(edge["psi"][0]),
        H0_per_nm=float(m.geometry(np.array([0.0]))["kappa"][0]), z0_nm=float(m.z(0.0)),
        energy_helfrich_kBT=helf / kbt, energy_tension_kBT=tension / kbt,
        energy_pressure_kBT=pressure / kbt, energy_total_kBT=(helf + tension + pressure) / kbt,
        energy_bending_H2_kBT=bend / kbt)
    # --- force balance (dimensionless: lengths R0, rigidities k_bare, tension k_bare / R0^2)
    gd = m.geometry(tt)
    ad = A(tt) / unit
    hd = _mean_curvature(gd) * R0
    cd, kd = dim.c(ad), dim.k(ad)
    # d lambda / dt (t in nm) = (d lambda / d alpha)(d alpha / dt), d alpha / dt = r v / R0^2
    dlam_dt = (2.0 * kd * (hd - cd) * dim.dc(ad) - dim.dk(ad) * (hd - cd) ** 2) * gd["r"] * gd["v"] / R0 ** 2
    Lam = make_interp_spline(tt, dlam_dt, k=5).antiderivative()
    lam_edge = dim.lam0 + kd[-1] * (hd[-1] ** 2 - cd[-1] ** 2)

    def fields(t):
        g = m.geometry(t)
        a = A(t) / unit
        return dict(v=g["v"], x=g["r"] / R0, psi=g["psi"], kap=g["kappa"] * R0,
                    h=_mean_curvature(g) * R0, c=dim.c(a), k=dim.k(a),
                    lam=lam_edge - (Lam(m.T) - Lam(t)))

    out.update(weak_force_balance(fields, m.T, R0, dim.pressure, fields(tq)))
    # does the sampling resolve the coat edge (C changes over 1/gamma of alpha there)?
    a_data = A(m.t) / unit
    band = np.abs(a_data - dim.alpha0) < 3.0 / dim.gamma
    out["coat_edge_width_nm"] = out["coat_edge_spacing_nm"] = ""
    if dim.c0 != 0.0 or dim.k_ratio != 1.0:
        r_c = float(np.interp(dim.alpha0, a_data, m.r(m.t)))
        out["coat_edge_width_nm"] = R0 ** 2 / (dim.gamma * max(r_c, 1e-9))   # ds = R0^2 dalpha / r
        inside = np.nonzero(band)[0]
        lo_i, hi_i = max(inside.min() - 1, 0) if inside.size else 0, min(inside.max() + 1, len(m.t) - 1) if inside.size else 0
        near = np.searchsorted(m.t, np.interp(dim.alpha0, a_data, m.t))
        lo_i, hi_i = (lo_i, hi_i) if inside.size else (max(near - 1, 0), min(near, len(m.t) - 1))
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


def external_check(path, scene, solution, casmem_message="", noise=None) -> dict:
    """The external meridian in `path` against `scene` and casmem's `solution` of it (None if
    casmem has none: then only the scene's own criteria are judged)."""
    r, z, note = read_meridian_csv(path)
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
        R0 = scene.dimensionless().R0
        e_unit = scene.dimensionless().energy_unit_pN_nm / scene.kbt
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


# ============================================================================ output
def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else repr(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return v


def out_paths(out, default_dir: Path, stem: str = "check"):
    """(csv path, json path) from --out (a .csv file, or a directory) or the default directory."""
    if out:
        p = Path(out)
        if p.suffix.lower() == ".csv":
            return p, p.with_suffix(".json")
        return p / f"{stem}.csv", p / f"{stem}.json"
    return default_dir / f"{stem}.csv", default_dir / f"{stem}.json"


def write_report(rows: list, columns: list, meta: dict, csv_path: Path, json_path: Path) -> None:
    from .outputs import atomic_write
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: _fmt(r.get(k, "")) for k in columns})
    atomic_write(csv_path, buf.getvalue().encode())
    doc = dict(meta, rows=[{k: _fmt(r.get(k, "")) for k in columns} for r in rows])
    atomic_write(json_path, json.dumps(doc, indent=1, default=str).encode())


def provenance(**extra) -> dict:
    from .outputs import versions
    from .physics import ENERGY_CONVENTION
    return dict(casmem_check=1, versions=versions(), energy_convention=ENERGY_CONVENTION,
                created=time.strftime("%Y-%m-%dT%H:%M:%S%z"), **extra)


TABLE = [("step", "step", "{}"), ("scan_value", "value", "{:.6g}"), ("bvp_status", "bvp", "{}"),
         ("dH0_rel", "dH0_rel", "{:+.1e}"), ("dz0_nm", "dz0_nm", "{:+.1e}"),
         ("dedge_radius_nm", "dRedge_nm", "{:+.1e}"), ("dE_helfrich_rel", "dEhelf", "{:+.1e}"),
         ("dE_total_rel", "dEtot", "{:+.1e}"), ("dtension_max_rel_lam0", "dlam/lam0", "{:.1e}"),
         ("first_integral_max_rel", "FI_max", "{:.1e}"), ("first_integral_away_rel", "FI_away", "{:.1e}"),
         ("edge_gap_H0_rel", "gap_H0", "{:+.1e}"), ("verdict", "verdict", "{}")]


def format_row(row, table=TABLE, header=False) -> str:
    cells = []
    for key, title, fmt in table:
        v = row.get(key, "")
        if header:
            s = title
        elif v == "" or v is None:
            s = "-"
        else:
            try:
                s = fmt.format(v)
            except (ValueError, TypeError):
                s = str(v)
        cells.append(s.rjust(10) if key not in ("verdict",) else s)
    return " ".join(cells)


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


# ============================================================================ the command
def main_check(args) -> int:
    """`casmem check`; returns the exit code (0 all consistent, 1 something far off, 2 bad input)."""
    import sys
    try:
        return _main(args)
    except CheckError as exc:
        print(f"casmem check: error: {exc}", file=sys.stderr)
        return 2


def _main(args) -> int:
    from .scene import scene_from_config
    from . import config as cfgmod
    target = Path(args.target)
    steps = parse_steps(args.steps)
    if steps is not None and args.every is not None:
        raise CheckError("give --steps or --every, not both")
    if not target.exists():
        raise CheckError(f"{target}: no such run directory or config file")
    run = is_run_dir(target)
    if target.is_dir() and not run:
        raise CheckError(f"{target}: a directory without run.json or checkpoints/; pass a run directory "
                         f"written by `casmem run` or a config file")
    if run and args.set:
        raise CheckError("--set applies to a config; a run directory is checked with its own config")
    quiet = getattr(args, "quiet", False)
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    tol, max_nodes = args.bvp_tol, args.bvp_max_nodes

    if args.external:
        ext = Path(args.external)
        read_meridian_csv(ext)                    # bad CSV: exit 2 before any solve
        if run:
            meta, base, ckpts = load_run(target)
            pick = steps or [max(ckpts)]
            if len(pick) != 1 or pick[0] not in ckpts:
                raise CheckError(f"--external with a run directory: name one step with --steps K "
                                 f"(steps {min(ckpts)}..{max(ckpts)})")
            item = rebuild(base, ckpts[pick[0]])
            scene, sol, msg, config = item.scene, item.solution, item.note, meta.get("config")
        else:
            scene = scene_from_config(target, args.set)
            at = args.at
            if at is not None and scene.get("scan.parameter") is None:
                raise CheckError("--at picks a value of the config's scan, and this config has none "
                                 "(set the value itself with --set KEY=VALUE)")
            sol, msg = solution_at(scene, at)
            config = scene.cfg
            if at is not None and scene.get("scan.parameter") is not None:
                scene = scene.with_value(scene.get("scan.parameter"), at)
        row = external_check(ext, scene, sol, msg, noise=args.noise)
        csv_p, json_p = out_paths(args.out, ext.parent, ext.stem + ".check")
        write_report([row], EXTERNAL_COLUMNS, provenance(
            kind="external", target=str(target), external=str(ext), at=args.at, config=config,
            thresholds=EXTERNAL_THRESHOLDS,
            method="quintic splines r(t), z(t) in arc length, mirrored through the pole: least squares "
                   f"(knots every 3rd/2nd point, or interpolation, within {FIT_NM:g} nm) for noise <= "
                   f"{SMOOTH_NM:g} nm, else FITPACK smoothing with n sigma^2; material area by quadrature; "
                   "tension from the tangential equation and the natural edge value; force balance "
                   f"averaged over {WINDOW_NM:g} nm cos^2 windows (moment term by parts)"),
            csv_p, json_p)
        print(format_external(row))
        print(f"-> {csv_p}")
        return 0 if row["verdict"] == "consistent" else 1

    if args.at is not None:
        raise CheckError("--at only goes with --external (it picks the scan value to compare with)")
    if run:
        meta, base, ckpts = load_run(target)
        pick = select_steps(list(ckpts), steps, args.every)
        config, default_dir = meta.get("config"), target
        items = (rebuild(base, ckpts[k]) for k in pick)
        say(f"checking {len(pick)} of {len(ckpts)} steps of {target} against the shape equations "
            f"(solve_bvp tol {tol:g}, edge {args.edge})")
    else:
        scene = scene_from_config(target, args.set)
        config = scene.cfg
        d = scene.get("output.dir")
        default_dir = Path(d) if d else Path("results") / cfgmod.slug(scene.get("name"))
        say(f"solving {target} ...")
        items = items_from_config(scene, steps, args.every)
        say(f"checking {len(items)} solutions against the shape equations (solve_bvp tol {tol:g}, edge {args.edge})")
    say(format_row({}, header=True))
    rows = []
    for item in items:
        row = check_item(item, args.edge, tol, max_nodes)
        rows.append(row)
        say(format_row(row))
    for row in rows:
        if row["message"]:
            say(f"  step {row['step']}: {row['message']}")
    csv_p, json_p = out_paths(args.out, default_dir)
    write_report(rows, RUN_COLUMNS, provenance(
        kind="nlp_vs_bvp", target=str(target), config=config, edge=args.edge,
        bvp={"tol": tol, "max_nodes": max_nodes}, thresholds=BVP_THRESHOLDS,
        first_integral="max |F| / force scale (casmem.bvp.first_integral_residual on the NLP's arrays, "
                       "L by finite differences; scale: max of the sum of |terms| other than L cos psi); "
                       f"'away': |alpha - alpha0| > {FI_AWAY:g}/gamma"), csv_p, json_p)
    n_ok = sum(r["verdict"] == "consistent" for r in rows)
    n_far = sum(r["verdict"] == "far off" for r in rows)
    n_un = sum(r["verdict"] == "unchecked" for r in rows)
    n_nj = sum(r["verdict"] == "" for r in rows)
    print(f"{n_ok} consistent, {n_far} far off, {n_un} unchecked"
          + (f", {n_nj} not judged (paper edge)" if n_nj else "") + f" (of {len(rows)}) -> {csv_p}")
    return 1 if n_far else 0
