"""Step records (checkpoints/step_NNNNN.npz): what --resume continues from, bit for bit."""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Optional

import numpy as np

from ..model import config as cfgmod
from ..transcription.nlp import Structure, problem_for
from ..transcription.solution import Solution
from .provenance import json_default
from .rows import TEXT_COLUMNS

CHECKPOINT_FORMAT = 3        # a step record: row, meta, loop state and the Solution's raw NLP data
_KEPT = ("status", "message", "solver", "ipopt_status", "iterations", "seconds", "kkt_residual")


def solution_arrays(sol: Solution) -> dict:
    """What a record keeps of a Solution: its raw NLP data (w, multipliers, parameters) as
    arrays and its solver outcome and structure as one JSON; everything else follows.

    npz keeps float64 arrays bit for bit, JSON writes floats by repr (which reads back to the
    same double), and Problem.read is deterministic, so `solution_from_arrays` returns the
    Solution the run had in memory: a resumed run warm-starts from exactly the same point.
    """
    scalars = {k: getattr(sol, k) for k in _KEPT}
    scalars["structure"] = asdict(sol.structure)
    return {"w": sol.w, "lam_g": sol.lam_g, "lam_x": sol.lam_x, "p": sol.p,
            "solution": np.array(json.dumps(scalars, default=json_default))}


def solution_from_arrays(z) -> Solution:
    scalars = json.loads(str(z["solution"]))
    prob = problem_for(Structure(**scalars.pop("structure")))
    solver, ipopt_status = scalars.get("solver"), scalars["ipopt_status"]
    if solver is None:          # a record from before `solver`: "newton" stood in ipopt_status
        solver = "newton" if ipopt_status == "newton" else "ipopt"
        ipopt_status = None if solver == "newton" else ipopt_status
    return prob.read(np.array(z["w"]), np.array(z["lam_g"]), np.array(z["lam_x"]), np.array(z["p"]),
                     scalars["status"], scalars["message"], ipopt_status, scalars["iterations"],
                     scalars["seconds"], scalars["kkt_residual"], solver=solver)


def read_checkpoint(path: Path) -> Optional[dict]:
    """One step record (with its Solution rebuilt), or None if the file is missing, damaged or
    of another format."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if "record" not in z.files:
                return None
            rec = json.loads(str(z["record"]))
            if rec.get("format") != CHECKPOINT_FORMAT:
                return None
            rec["solution"] = solution_from_arrays(z)
        row = rec.get("row")
        if isinstance(row, dict):
            if "tension_pN_per_nm" in row and "edge_tension_pN_per_nm" not in row:
                # a record from before the rename (a vesicle row has both: its tension is the multiplier)
                row["edge_tension_pN_per_nm"] = row.pop("tension_pN_per_nm")
            for k, v in row.items():                # written when missing numbers were "": None now
                if v == "" and k not in TEXT_COLUMNS:
                    row[k] = None
        return rec
    except Exception:   # a damaged file is an unfinished step, whatever numpy raises
        return None


def config_differences(old: dict, new: dict, ignore=("output.dir",)) -> list:
    """'key: old -> new' for every resolved key that differs (where results go excepted)."""
    fo, fn = cfgmod.flatten(cfgmod.identity(old or {})), cfgmod.flatten(cfgmod.identity(new))
    missing = "(absent)"
    return [f"{k}: {fo.get(k, missing)!r} in the run, {fn.get(k, missing)!r} now"
            for k in sorted(set(fo) | set(fn))
            if k not in ignore and fo.get(k, missing) != fn.get(k, missing)]


def load_records(d: Path, run_id: str) -> list:
    """The run's step records 0, 1, 2, ... up to the first missing or damaged one, or one of
    another run. Steps are written in order, so anything after a gap was never confirmed by the
    steps before it: the writer removes those of its own (RunWriter; never another file)."""
    records = []
    while True:
        rec = read_checkpoint(d / f"step_{len(records):05d}.npz")
        if rec is None or rec.get("run_id") != run_id or rec.get("step") != len(records):
            break
        records.append(rec)
    return records
