"""Step records (checkpoints/step_NNNNN.npz): what --resume continues from, bit for bit."""
from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path
from typing import Optional

import numpy as np

from ..model import config as cfgmod
from ..transcription.solution import Solution
from .provenance import json_default

CHECKPOINT_FORMAT = 2        # a step record: row, meta, loop state and the whole Solution


def solution_arrays(sol: Solution) -> dict:
    """Every field of a Solution as npz entries: arrays as they are, the rest as one JSON.

    npz keeps float64 arrays bit for bit and JSON writes floats by repr, which reads
    back to the same double, so `solution_from_arrays` returns the Solution the run
    had in memory: a resumed run warm-starts from exactly the same point.
    """
    arrays, scalars = {}, {}
    for f in fields(Solution):
        v = getattr(sol, f.name)
        if isinstance(v, np.ndarray):
            arrays[f.name] = v
        else:
            scalars[f.name] = v
    arrays["solution"] = np.array(json.dumps(scalars, default=json_default))
    return arrays


def solution_from_arrays(z) -> Solution:
    scalars = json.loads(str(z["solution"]))
    arrays = {f.name: np.array(z[f.name]) for f in fields(Solution) if f.name not in scalars}
    return Solution(**scalars, **arrays)


def read_checkpoint(path: Path) -> Optional[dict]:
    """One step record, or None if the file is missing, damaged or of another format."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if "record" not in z.files:
                return None
            rec = json.loads(str(z["record"]))
            if rec.get("format") != CHECKPOINT_FORMAT:
                return None
            prof = {k[len("profile_"):]: np.array(z[k]) for k in z.files if k.startswith("profile_")}
            if prof:
                prof["step"] = int(prof["step"])
            rec["profile"] = prof or None
            rec["solution"] = solution_from_arrays(z)
        return rec
    except Exception:   # a damaged file is an unfinished step, whatever numpy raises
        return None


def config_differences(old: dict, new: dict, ignore=("output.dir",)) -> list:
    """'key: old -> new' for every resolved key that differs (where results go excepted)."""
    fo, fn = cfgmod.flatten(old or {}), cfgmod.flatten(new)
    missing = "(absent)"
    return [f"{k}: {fo.get(k, missing)!r} in the run, {fn.get(k, missing)!r} now"
            for k in sorted(set(fo) | set(fn))
            if k not in ignore and fo.get(k, missing) != fn.get(k, missing)]


def load_records(d: Path, run_id: str) -> list:
    """The run's step records 0, 1, 2, ... up to the first missing or damaged one.

    Steps are written in order, so anything after a gap was never confirmed by the
    steps before it: those files are removed (the resumed run rewrites them).
    """
    records = []
    while True:
        rec = read_checkpoint(d / f"step_{len(records):05d}.npz")
        if rec is None or rec.get("run_id") != run_id or rec.get("step") != len(records):
            break
        records.append(rec)
    for p in d.glob("step_*.npz"):
        try:
            k = int(p.stem.split("_")[1])
        except (IndexError, ValueError):
            continue
        if k >= len(records):
            p.unlink(missing_ok=True)
    return records


