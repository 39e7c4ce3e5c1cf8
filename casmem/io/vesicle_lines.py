"""A vesicle sweep's lines in the (v, c0) plane: lines.csv / lines.json (the transition lines,
casmem.sweeps.vesicle_lines) and fold_lines.csv / fold_lines.json (the fold lines,
casmem.sweeps.vesicle_folds; read back to reuse finished lines on a rerun)."""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from .atomic import atomic_write
from .provenance import json_default

LINE_COLUMNS = ["pair", "branch_a", "branch_b", "c0", "spontaneous_curvature_per_nm", "v", "e", "status", "lowest",
                "crossing", "v_range_a", "v_range_b", "case_a", "case_b", "axes", "note"]
FOLD_COLUMNS = ["branch", "status", "seed_case", "seed_c0", "seed_spontaneous_curvature_per_nm", "stop_c0",
                "stop_spontaneous_curvature_per_nm", "first_c0", "first_v", "first_e", "last_c0", "last_v", "last_e",
                "points", "solves", "intervals", "seconds", "message"]


def _cell(v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    if isinstance(v, dict):
        return " ".join(f"{k}={x!r}" for k, x in v.items())
    return v


def _csv(path: Path, columns: list, rows: list) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: _cell(r.get(k)) for k in columns})
    atomic_write(path, buf.getvalue().encode())


def _clean(rows: list) -> list:
    """nan as null (JSON has no nan)."""
    return [{k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in r.items()} for r in rows]


def write_lines(out, rows: list, statuses: dict) -> None:
    out = Path(out)
    _csv(out / "lines.csv", LINE_COLUMNS, rows)
    meta = {"casmem_vesicle_lines": 1, "columns": {
        "pair": "branch_a/branch_b, two sweep.branches labels at the same axis values",
        "v, e": "the reduced volume where the two branches' energies e = E / (8 pi kappa) are equal, and that e",
        "c0": "2 C R0, C = spontaneous_curvature_per_nm (1/nm), R0 = sqrt(A / 4 pi)",
        "v_range_a, v_range_b": "the v each branch spans before its first jump (or traced fold)",
        "lowest": "a crossing below every other branch computed at these axis values: a transition of the lowest "
                  "branch (SBL's D lines); false: between metastable branches",
        "status": statuses}, "lines": _clean(rows)}
    atomic_write(out / "lines.json", json.dumps(meta, indent=1, default=json_default).encode())


def write_fold_lines(out, rows: list) -> None:
    out = Path(out)
    _csv(out / "fold_lines.csv", FOLD_COLUMNS, rows)
    meta = {"casmem_fold_lines": 1, "columns": {
        "branch": "the sweep.branches label whose scan is a vesicle.reduced_volume trace",
        "seed_case": "the case (the first sweep.x value whose trace found a fold) that seeds the line",
        "status": "ok (followed to the stop), partial (stopped before), failed, no fold (no case of the branch "
                  "traced one), skipped (the only seed is at the stop)",
        "first_*, last_*": "the line's points of lowest and highest c0 (v, e = E / (8 pi kappa))",
        "curve.points": "the fold line (casmem.fold_curve in membrane.spontaneous_curvature)"},
        "fold_lines": _clean(rows)}
    atomic_write(out / "fold_lines.json", json.dumps(meta, indent=1, default=json_default).encode())


def load_fold_lines(out) -> list:
    """The rows of OUT/fold_lines.json ([] if absent or unreadable)."""
    try:
        return list(json.loads((Path(out) / "fold_lines.json").read_text())["fold_lines"])
    except (OSError, ValueError, KeyError, TypeError):
        return []


def load_lines(out) -> list:
    try:
        return list(json.loads((Path(out) / "lines.json").read_text())["lines"])
    except (OSError, ValueError, KeyError, TypeError):
        return []
