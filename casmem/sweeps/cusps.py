"""The fold curves of a sweep (sweep.fold_curves): per nonzero C0 of the grid, the fold curve,
its cusp and the open boundary (casmem.solvers.foldcurve) on the sweep's own scaled scene;
written to cusps.csv and cusps.json (casmem.io.cusps), drawn as the bistable band on
phase_diagram.png.

Each fold curve is seeded by a trace at a tension inside the bistable range: the sweep's
snapthrough case of that C0 with Ves nearest START_VES if there is one (it has both folds),
else the tension of Ves = START_VES. The mesh scales with the bud below the reference C0
(`fold_curve_intervals`). A failed continuation is a row with its status and message, never
an exception.
"""
from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from typing import Optional

from ..model import config as cfgmod
from ..model.physics import vesiculation_number
from .plan import axis, case_config, config_hash

# The middle of the band measured at C0 = 0.01..0.05 (0.950 < Ves < 1.612, docs/foldcurve.md).
START_VES = 1.25

@dataclass(frozen=True)
class CuspJob:
    c0: float
    tension: float           # the seed trace's tension
    seeded_by: str
    cfg: dict                # the scaled case config at (tension, c0)
    hash: str


def start_tension(cfg: dict, c0: float, recs: list) -> tuple[float, str]:
    """(the seed tension at this C0, what chose it)."""
    snaps = [r for r in recs if r.get("classification") == "snapthrough"
             and r["spontaneous_curvature_per_nm"] == c0]
    if snaps:
        r = min(snaps, key=lambda r: abs(r["vesiculation_number"] - START_VES))
        return float(r["edge_tension_pN_per_nm"]), f"the snapthrough case {r['case']}"
    k = cfg["membrane"]["bending_rigidity"]
    return k * (c0 / (2 * START_VES)) ** 2, f"Ves = {START_VES:g} (no snapthrough case at this C0)"


def fold_curve_intervals(cfg: dict, c0: float) -> int:
    """mesh.intervals for the fold curve at C0: scaled with the bud, N max(1, C_ref / |C0|), when
    the sweep scales the scene (sweep.scale_with_c0). The mesh is not scale-aware: its coat-edge
    width is fixed in material area, so a larger bud needs more intervals for the same accuracy.
    Measured against the shape equations (scripts/cusp_table.py): at C0 = 0.01 1/nm, 120
    intervals put the open-side folds 5e-7 and the open boundary 5e-6 off, 240 intervals 3e-9
    and 5e-8; at C0 >= 0.02, 120 intervals give 1e-8 or better. Ordinary runs keep their mesh.
    The fold curve is not under the error control (a fixed mesh): with mesh.intervals null (the
    default, the error control's) its base is the measured DEFAULT_MESH's 120 intervals."""
    from ..transcription.mesh import DEFAULT_MESH
    n = cfg["mesh"]["intervals"]
    n = DEFAULT_MESH[0] if n is None else int(n)
    c_ref = cfg["coat"]["spontaneous_curvature"]
    if not cfg["sweep"]["scale_with_c0"] or not c_ref or abs(c0) >= abs(c_ref):
        return n
    return int(math.ceil(n * abs(c_ref / c0)))


def plan_cusps(cfg: dict, recs: list) -> list[CuspJob]:
    """One job per nonzero C0 of the grid (none unless the scan is of the coat area)."""
    if cfg["scan"]["parameter"] != "coat.area" or cfg["load"]["type"] is not None:
        return []
    jobs = []
    for c0 in axis(cfg, "spontaneous_curvature"):
        c0 = float(c0)
        if c0 == 0.0:
            continue
        t, why = start_tension(cfg, c0, recs)
        cc = case_config(cfg, t, c0, {"mesh.intervals": fold_curve_intervals(cfg, c0)})
        jobs.append(CuspJob(c0, t, why, cc, config_hash(cc)))     # (a case's hash: the same config, the same job)
    return jobs


def run_cusp(job: CuspJob) -> dict:
    """The fold curve of one job as a cusps.csv row plus its curve (in the worker; never raises)."""
    from ..model.scene import Scene
    from ..solvers.foldcurve import fold_curve
    t0 = time.perf_counter()
    k = job.cfg["membrane"]["bending_rigidity"]
    row = {"spontaneous_curvature_per_nm": job.c0, "start_tension_pN_per_nm": job.tension,
           "start_vesiculation_number": vesiculation_number(job.c0, k, job.tension), "seeded_by": job.seeded_by,
           "intervals": job.cfg["mesh"]["intervals"], "hash": job.hash}
    try:
        fc = fold_curve(Scene(job.cfg))
    except Exception as exc:          # noqa: BLE001 - recorded, the sweep goes on
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(limit=8),
                   seconds=time.perf_counter() - t0, points=0, solves=0, curve=None)
        return row
    c = fc.cusp
    row.update(status=fc.status, message=fc.message, points=len(fc.points), solves=fc.solves,
               cusp_tension_pN_per_nm=None if c is None else c.tension_pN_per_nm,
               cusp_vesiculation_number=None if c is None else c.vesiculation_number,
               cusp_coat_area_nm2=None if c is None else c.coat_area_nm2,
               cusp_tip_curvature_per_nm=None if c is None else c.tip_curvature_per_nm,
               open_boundary_tension_pN_per_nm=fc.open_boundary_tension_pN_per_nm,
               open_boundary_vesiculation_number=fc.open_boundary_vesiculation_number,
               open_boundary_coat_area_nm2=fc.open_boundary_coat_area_nm2,
               seconds=time.perf_counter() - t0, curve=fc.as_dict())
    return row


def lost_cusp(job: CuspJob, why: str) -> dict:
    """The row of a job whose worker was lost (in the parent): failed, with why."""
    k = job.cfg["membrane"]["bending_rigidity"]
    return {"spontaneous_curvature_per_nm": job.c0, "start_tension_pN_per_nm": job.tension,
            "start_vesiculation_number": vesiculation_number(job.c0, k, job.tension), "seeded_by": job.seeded_by,
            "intervals": job.cfg["mesh"]["intervals"], "hash": job.hash, "status": "failed", "message": why,
            "seconds": 0.0, "points": 0, "solves": 0, "curve": None}


def fold_curves_wanted(cfg: dict) -> bool:
    try:
        return bool(cfgmod.get(cfg, "sweep.fold_curves"))
    except (KeyError, TypeError):
        return False


def band(rows: list) -> Optional[list]:
    """[(C0, lambda0 cusp, lambda0 open boundary, Ves cusp, Ves open)] of the rows with both."""
    out = [(r["spontaneous_curvature_per_nm"], r["cusp_tension_pN_per_nm"], r["open_boundary_tension_pN_per_nm"],
            r["cusp_vesiculation_number"], r["open_boundary_vesiculation_number"])
           for r in rows if r.get("cusp_tension_pN_per_nm") and r.get("open_boundary_tension_pN_per_nm")]
    return sorted(out) or None
