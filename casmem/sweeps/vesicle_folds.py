"""The fold lines of a vesicle sweep (sweep.fold_curves with sweep.x.key
membrane.spontaneous_curvature): per branch whose scan is a trace in vesicle.reduced_volume, the
fold line in C of its first traced fold (casmem.solvers.foldcurve; e.g. SBL's M^pear, the pear's
maximum of v), seeded by the branch's case at the first sweep.x value whose trace found a fold
and followed to the last sweep.x value; written to fold_lines.csv and fold_lines.json
(casmem.io.vesicle_lines), drawn on phase_diagram.png. A failed line is a row with its status
and message, never an exception; a finished line (ok, partial) is reused on a rerun with the
same job hash (its seed config and stop).
"""
from __future__ import annotations

import hashlib
import json
import math
import time
import traceback
from dataclasses import dataclass
from typing import Optional

KEY = "membrane.spontaneous_curvature"


@dataclass(frozen=True)
class FoldLineJob:
    branch: Optional[str]          # the sweep.branches label (None: no branches)
    seed_case: Optional[str]       # the case whose config seeds the line (None: no case has a fold)
    seed: Optional[float]          # its C (1/nm)
    stop: float                    # the last sweep.x value (1/nm)
    R0: float                      # nm: c0 = 2 C R0
    cfg: Optional[dict]            # the seed case's config
    hash: str
    why_not: str = ""              # why there is no line to compute (seed_case None, or seed == stop)


def _traced(cfg: dict) -> bool:
    return cfg["scan"]["parameter"] == "vesicle.reduced_volume" and cfg["scan"]["method"] == "trace"


def _has_fold(rec: Optional[dict]) -> bool:
    return bool(rec) and rec.get("classification") != "failed" and any(
        f.get("kind") == "traced" for f in rec.get("folds") or [])


def job_hash(cfg: Optional[dict], stop: float) -> str:
    """The seed config's case hash (casmem.sweeps.plan.config_hash) and the stop."""
    from .plan import config_hash
    return hashlib.sha256(json.dumps({"config": config_hash(cfg or {}), "stop": stop}).encode()).hexdigest()[:16]


def plan_fold_lines(cfg: dict, cases: list, recs: dict) -> list[FoldLineJob]:
    """One job per traced branch of a vesicle sweep that asks for fold lines ([] otherwise);
    `recs` maps a case name to its finished record."""
    if cfg.get("geometry") != "vesicle" or not cfg["sweep"]["fold_curves"] or cfg["sweep"]["x"]["key"] != KEY:
        return []
    jobs, labels = [], list(dict.fromkeys(c.branch for c in cases))
    for label in labels:
        mine = sorted((c for c in cases if c.branch == label), key=lambda c: c.index)
        if not mine or not _traced(mine[0].cfg):
            continue
        stop = mine[-1].axes[0][1]
        R0 = math.sqrt(mine[0].cfg["vesicle"]["area"] / (4 * math.pi))
        seed = next((c for c in mine if _has_fold(recs.get(c.name))), None)
        if seed is None:
            jobs.append(FoldLineJob(label, None, None, stop, R0, None, job_hash(None, stop),
                                    "no case of the branch traced a fold"))
            continue
        why = ("the first case with a traced fold is at the last sweep.x value: no line to follow"
               if seed.axes[0][1] == stop else "")
        jobs.append(FoldLineJob(label, seed.name, seed.axes[0][1], stop, R0, seed.cfg, job_hash(seed.cfg, stop), why))
    return jobs


def _row(job: FoldLineJob) -> dict:
    c0 = lambda C: None if C is None else 2 * C * job.R0
    return {"branch": job.branch, "seed_case": job.seed_case, "seed_spontaneous_curvature_per_nm": job.seed,
            "seed_c0": c0(job.seed), "stop_spontaneous_curvature_per_nm": job.stop, "stop_c0": c0(job.stop),
            "intervals": None if job.cfg is None else job.cfg["mesh"]["intervals"], "hash": job.hash,
            "points": 0, "solves": 0, "seconds": 0.0, "curve": None}


def unplanned(job: FoldLineJob) -> dict:
    """The row of a job with nothing to compute (no seed, or the seed at the stop)."""
    return dict(_row(job), status="no fold" if job.seed_case is None else "skipped", message=job.why_not)


def run_fold_line(job: FoldLineJob) -> dict:
    """The fold line of one job as a fold_lines.csv row plus its curve (in the worker; never raises)."""
    from ..model.scene import Scene
    from ..solvers.foldcurve import fold_curve
    t0 = time.perf_counter()
    row = _row(job)
    try:
        fc = fold_curve(Scene(job.cfg), parameter=KEY, stop=job.stop)
    except Exception as exc:          # noqa: BLE001 - recorded, the sweep goes on
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc(limit=8),
                   seconds=time.perf_counter() - t0)
        return row
    pts = sorted(fc.points, key=lambda p: p.spontaneous_curvature_per_nm)
    ends = {"first": pts[0] if pts else None, "last": pts[-1] if pts else None}
    row.update(status=fc.status, message=fc.message, points=len(fc.points), solves=fc.solves,
               intervals=fc.intervals, seconds=time.perf_counter() - t0, curve=fc.as_dict(),
               **{f"{k}_{q}": None if p is None else getattr(p, a) for k, p in ends.items()
                  for q, a in (("c0", "reduced_spontaneous_curvature"), ("v", "reduced_volume"),
                               ("e", "energy_reduced"))})
    return row


def lost_fold_line(job: FoldLineJob, why: str) -> dict:
    """The row of a job whose worker was lost (in the parent): failed, with why."""
    return dict(_row(job), status="failed", message=why)


def line_points(row: dict) -> list:
    """[(c0, v, e)] of a fold line row's points, sorted in c0 ([] without a curve)."""
    pts = (row.get("curve") or {}).get("points") or []
    return sorted((p["reduced_spontaneous_curvature"], p["reduced_volume"], p["energy_reduced"]) for p in pts
                  if p.get("reduced_volume") is not None)
