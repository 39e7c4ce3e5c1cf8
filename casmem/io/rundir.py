"""Solution -> physical rows, and the run directory (written as results come, atomically)."""
from __future__ import annotations

import csv
import io
import json
import os
import platform
import tempfile
import time
import uuid
from dataclasses import fields
from pathlib import Path
from typing import Optional

import numpy as np

from ..model import config as cfgmod
from ..transcription.solution import Solution
from ..model.energy import ENERGY_CONVENTION
from ..model.physics import R0_NM
from ..model.scene import Scene

TMP_SUFFIX = ".tmp"          # atomic_write's temp files: ".<name>.<random>.tmp"
CHECKPOINT_FORMAT = 2        # a step record: row, meta, loop state and the whole Solution
_UMASK = os.umask(0)
os.umask(_UMASK)


class ResumeError(cfgmod.ConfigError):
    """A run directory that --resume cannot continue (the CLI exits with 2)."""

SUMMARY_COLUMNS = [
    "step", "scan_value", "coat_area_nm2", "spontaneous_curvature_per_nm", "tension_pN_per_nm",
    "tip_curvature_per_nm", "tip_height_nm", "neck_radius_nm", "edge_radius_nm",
    "energy_total_kBT", "energy_helfrich_kBT", "energy_bending_H2_kBT", "energy_tension_kBT",
    "energy_pressure_kBT", "force_pN", "branch", "status", "iterations", "solve_seconds",
    # beyond the contract
    "pressure_pN_per_nm2", "coat_bending_rigidity_pN_nm", "patch_radius_nm",
    "load_displacement_nm", "load_target", "volume_nm3", "kkt_residual", "flag", "message",
]

UNITS = {
    "length": "nm", "area": "nm^2", "curvature": "1/nm", "tension": "pN/nm",
    "pressure": "pN/nm^2", "force": "pN", "energy": "kBT (summary), see kBT_pN_nm",
    "rigidity": "pN nm", "time": "s (wall clock)",
}


def solution_row(scene: Scene, sol: Solution, step: int, scan_value, flag: str = "") -> dict:
    """One summary row in physical units."""
    dim = scene.dimensionless()
    R0 = dim.R0
    e_kbt = dim.energy_unit_pN_nm / scene.kbt
    ok = sol.converged
    neck = sol.neck_radius() if ok else None
    row = {
        "step": step,
        "scan_value": "" if scan_value is None else scan_value,
        "coat_area_nm2": scene.get("coat.area"),
        "spontaneous_curvature_per_nm": scene.get("coat.spontaneous_curvature"),
        "tension_pN_per_nm": scene.get("membrane.tension"),
        "pressure_pN_per_nm2": scene.get("membrane.pressure"),
        "coat_bending_rigidity_pN_nm": scene.k_coat,
        "patch_radius_nm": scene.get("membrane.patch_radius"),
        "branch": "stable" if ok else "",
        "status": sol.status,
        "iterations": sol.iterations,
        "solve_seconds": round(sol.seconds, 6),
        "kkt_residual": sol.kkt_residual,
        "flag": flag,
        "message": sol.message,
    }
    if ok:
        e = sol.energies
        row.update({
            "tip_curvature_per_nm": sol.tip_curvature / R0,
            "tip_height_nm": sol.tip_height * R0,
            "neck_radius_nm": "" if neck is None else neck * R0,
            "edge_radius_nm": sol.edge_radius * R0,
            "energy_total_kBT": e["total"] * e_kbt,
            "energy_helfrich_kBT": e["helfrich"] * e_kbt,
            "energy_bending_H2_kBT": e["bending_H2"] * e_kbt,
            "energy_tension_kBT": e["tension"] * e_kbt,
            "energy_pressure_kBT": e["pressure"] * e_kbt,
            "volume_nm3": e["volume"] * 2 * np.pi * R0 ** 3,
        })
        if sol.load_multiplier is not None:
            row["force_pN"] = force_pN(scene, sol)
            row["load_displacement_nm"] = sol.load_displacement * R0
    return {k: row.get(k, "") for k in SUMMARY_COLUMNS}


def force_pN(scene: Scene, sol: Solution) -> float:
    """Load amplitude from its multiplier; > 0 pulls the bud deeper or squeezes the neck.

    For g = G(u) - t, dE*/dt = -lam (CasADi's Lagrangian f + lam g), and the dead load
    of amplitude F conjugate to G balances when F = -dE/dG, i.e. F = lam in E* units.
    The sign flips for loads whose positive direction is -G (pull toward -z: G is a
    height; pinch inward: G is a radius), so F = lam * (2 pi k0 / R0) pN in both cases.
    """
    return sol.load_multiplier * scene.dimensionless().force_unit_pN


def profile_arrays(scene: Scene, sol: Solution) -> dict:
    R0 = R0_NM
    return {
        "s_nm": sol.s * R0, "r_nm": sol.x * R0, "z_nm": sol.y * R0, "psi": sol.psi,
        "H_per_nm": sol.h / R0, "C_per_nm": sol.c / R0, "k_pN_nm": sol.k * scene.k_bare,
        "area_nm2": sol.alpha * 2 * np.pi * R0 ** 2,
        "node_area_nm2": sol.alpha_nodes[1:] * 2 * np.pi * R0 ** 2,
        "tension_pN_per_nm": sol.tension * scene.dimensionless().tension_unit_pN_per_nm,
    }


def atomic_write(path: Path, data: bytes, durable: bool = False) -> None:
    """Write to a temp file in the same folder, then rename: never half a file.

    The rename is atomic against a killed process; `durable` also fsyncs (power loss).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".", suffix=TMP_SUFFIX)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)     # mkstemp's 0600 would outlive the rename
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def remove_temp_files(d: Path) -> list:
    """Temp files a killed process left behind (never renamed into place, so never read)."""
    gone = []
    if d.is_dir():
        for p in d.glob(".*" + TMP_SUFFIX):
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone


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
    arrays["solution"] = np.array(json.dumps(scalars, default=_json_default))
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
    fo, fn = cfgmod._flatten(old or {}), cfgmod._flatten(new)
    missing = "(absent)"
    return [f"{k}: {fo.get(k, missing)!r} in the run, {fn.get(k, missing)!r} now"
            for k in sorted(set(fo) | set(fn))
            if k not in ignore and fo.get(k, missing) != fn.get(k, missing)]


def versions() -> dict:
    import casadi
    from .. import __version__
    from ..solvers import ipopt
    return {"casmem": __version__, "casadi": casadi.__version__, "ipopt": ipopt.version(),
            "numpy": np.__version__, "python": platform.python_version()}


class RunWriter:
    """The run directory: summary.csv, profiles.npz, run.json, rewritten atomically per step.

    Every step is first written to its own checkpoint (checkpoints/step_NNNNN.npz: the
    summary row, run.json's step entry, the continuation's loop state and the whole
    Solution). Those records are the ground truth: summary.csv, profiles.npz and
    run.json are views of them, so a run killed at any moment is continued by
    `resume=True` from its last complete record (`records`), with nothing lost and
    nothing counted twice.
    """

    def __init__(self, out_dir, scene: Scene, structure, resume: bool = False):
        self.dir = Path(out_dir)
        self.scene = scene
        self.rows: list[dict] = []
        self._csv_lines = [_csv_line(None)]    # summary.csv: the header, then one line per row
        self.profiles: list[dict] = []
        self.steps_meta: list[dict] = []
        self.folds: list[dict] = []
        self.events: list[str] = []
        self.records: list[dict] = []   # the finished steps of the run being resumed
        self.previous_status = None     # run.json status of the run being resumed
        self.notice = ""                # what resume found, for the user
        self.prior_seconds = 0.0
        self.started = time.time()
        self.meta = {
            "casmem_run": 1,
            "config": scene.cfg,
            "versions": versions(),
            "energy_convention": ENERGY_CONVENTION,
            "kBT_pN_nm": scene.kbt,
            "units": UNITS,
            "nondimensionalization": {"R0_nm": R0_NM, "k0_pN_nm": scene.k_bare,
                                      "alpha": "a / (2 pi R0^2)", "energy": "E / (2 pi k0)"},
            "structure": {k: getattr(structure, k) for k in ("intervals", "degree", "pressure", "rigidity", "load")},
            "sign_conventions": {
                "z": "bud grows toward z < 0 for C0 > 0; H(0) > 0",
                "pressure": "p > 0 pushes along +n (into the bud); E contains + p V",
                "force": "force_pN > 0 pulls the bud deeper (-z) or squeezes the neck (radially inward)",
                "tension_field": "lambda(a) from the local area multipliers; natural edge condition lambda(edge) = lambda0 + k H_edge^2",
            },
            "branch": "stable: IPOPT converged to a local minimizer (plain continuation cannot sit on an unstable equilibrium)",
        }
        has_run = (self.dir / "run.json").exists() or any(self.ckpt_dir.glob("step_*.npz"))
        if resume and has_run:
            self._load_previous()
        else:
            if resume:
                self.notice = f"--resume: no run in {self.dir} yet; starting a new one"
            self._start_fresh()

    PROFILE_EVERY = 25   # profiles.npz is re-assembled this often (and at the end)

    @property
    def ckpt_dir(self) -> Path:
        return self.dir / "checkpoints"

    @property
    def already_finished(self) -> bool:
        """The resumed run had ended and was written out: there is nothing to do."""
        return (self.previous_status == "finished" and bool(self.records)
                and bool(self.records[-1]["state"].get("done")))

    # --- start / resume ---------------------------------------------------------
    def _start_fresh(self) -> None:
        """A new run id goes into run.json before any old checkpoint is removed, so a
        kill in between can never let a later resume mix two runs' steps."""
        self.dir.mkdir(parents=True, exist_ok=True)
        self.meta["run_id"] = uuid.uuid4().hex
        self.flush()
        for p in list(self.ckpt_dir.glob("step_*.npz")) + [self.dir / "profiles.npz"]:
            p.unlink(missing_ok=True)
        remove_temp_files(self.dir)
        remove_temp_files(self.ckpt_dir)

    def _load_previous(self) -> None:
        hint = f"use a new --out DIR, or drop --resume to start over in {self.dir}"
        path = self.dir / "run.json"
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ResumeError(f"--resume: cannot read {path} ({exc}); {hint}") from None
        if not isinstance(old, dict) or not old.get("run_id"):
            raise ResumeError(f"--resume: {path} has no run_id (written by a casmem without --resume); {hint}")
        diff = config_differences(old.get("config"), self.scene.cfg)
        if diff:
            raise ResumeError(f"--resume: the resolved config differs from the run in {self.dir}: "
                              + "; ".join(diff) + f". Pass the same config and --set options, or {hint}")
        remove_temp_files(self.dir)
        remove_temp_files(self.ckpt_dir)
        self.meta["run_id"] = old["run_id"]
        for key, v in old.items():       # what other drivers stored (e.g. trace barriers)
            self.meta.setdefault(key, v)
        self.records = load_records(self.ckpt_dir, old["run_id"])
        self.previous_status = old.get("status")
        self.prior_seconds = float(old.get("wall_seconds") or 0.0)
        for rec in self.records:
            self.rows.append(rec["row"])
            self.steps_meta.append(rec["meta"])
            if rec["profile"] is not None:
                self.profiles.append(rec["profile"])
        if self.records:
            self.folds = list(self.records[-1]["folds"])
            self.events = list(self.records[-1]["events"])
        changed = [k for k in ("casmem", "casadi", "ipopt") if (old.get("versions") or {}).get(k) != self.meta["versions"][k]]
        if changed:
            self.events.append("resumed with other versions of " + ", ".join(changed)
                               + ": later steps may differ from an uninterrupted run")
        n = len(self.records)
        self.notice = (f"--resume: {n} finished step{'s' if n != 1 else ''} reloaded from {self.dir}"
                       + ("" if not changed else f" (note: {self.events[-1]})"))
        if not self.already_finished:
            self.events.append(f"resumed after {n} finished steps")

    # --- per step ---------------------------------------------------------------
    def add(self, row: dict, profile: Optional[dict], meta: dict, checkpoint: Optional[dict] = None,
            *, solution: Optional[Solution] = None, state: Optional[dict] = None) -> None:
        """Record one step: its checkpoint file first, then summary.csv and run.json.

        With `solution` and `state` (what continuation passes) the checkpoint is a full
        step record that --resume can continue from; `checkpoint` alone (a dict of
        arrays) writes the older warm-start file for drivers without resume.
        """
        if profile is not None:
            profile = dict(profile, step=row["step"])
        if solution is not None and state is not None:
            self.write_record(row, profile, meta, solution, state)
        elif profile is not None and checkpoint is not None:
            self.write_checkpoint(row["step"], profile, checkpoint)
        self.rows.append(row)
        if profile is not None:
            self.profiles.append(profile)
        self.steps_meta.append(meta)
        self.flush(profiles=len(self.rows) % self.PROFILE_EVERY == 0)

    def write_record(self, row, profile, meta, solution: Solution, state: dict) -> None:
        rec = {"format": CHECKPOINT_FORMAT, "run_id": self.meta["run_id"], "step": row["step"],
               "row": row, "meta": meta, "state": state, "folds": self.folds, "events": self.events}
        arrays = solution_arrays(solution)
        arrays["scan_value"] = np.array(np.nan if meta.get("scan_value") is None else meta["scan_value"])
        arrays["record"] = np.array(json.dumps(rec, default=_json_default))
        if profile is not None:
            arrays.update({("profile_" + k): v for k, v in profile.items()})
        self._write_npz(row["step"], arrays)

    def write_checkpoint(self, step: int, profile: dict, data: dict) -> None:
        """Per-step file (profile + NLP warm start), without a resume record."""
        self._write_npz(step, {**{("profile_" + k): v for k, v in profile.items()}, **data})

    def _write_npz(self, step: int, arrays: dict) -> None:
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        b = io.BytesIO()
        np.savez(b, **arrays)
        atomic_write(self.ckpt_dir / f"step_{step:05d}.npz", b.getvalue())

    def _summary_csv(self) -> str:
        """summary.csv text; rows are only appended, so each is formatted once."""
        lines = self._csv_lines
        lines.extend(_csv_line(r) for r in self.rows[len(lines) - 1:])
        return "".join(lines)

    def flush(self, final: bool = False, status: str = "running", profiles: bool = True) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        atomic_write(self.dir / "summary.csv", self._summary_csv().encode(), durable=final)
        if self.profiles and (profiles or final):
            arrays = {"step": np.array([p["step"] for p in self.profiles])}
            for key in self.profiles[0]:
                if key != "step":
                    arrays[key] = np.stack([p[key] for p in self.profiles])
            b = io.BytesIO()
            (np.savez_compressed if final else np.savez)(b, **arrays)
            atomic_write(self.dir / "profiles.npz", b.getvalue(), durable=final)
        meta = dict(self.meta, status=status, finished=status == "finished",
                    wall_seconds=self.prior_seconds + time.time() - self.started, steps=self.steps_meta,
                    folds=self.folds, events=self.events)
        atomic_write(self.dir / "run.json", json.dumps(meta, indent=1, default=_json_default).encode(), durable=final)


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


def _csv_line(row: Optional[dict]) -> str:
    """One summary.csv line: the header for None."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader() if row is None else w.writerow({k: _fmt(v) for k, v in row.items()})
    return buf.getvalue()


def _fmt(v):
    if isinstance(v, float):   # float(): numpy 2 reprs np.float64 as "np.float64(...)"
        return "" if not np.isfinite(v) else repr(float(v))
    return v


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
