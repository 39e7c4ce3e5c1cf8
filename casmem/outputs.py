"""Solution -> physical rows, and the run directory (written as results come, atomically)."""
from __future__ import annotations

import csv
import io
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Optional

import numpy as np

from .nlp import Solution
from .physics import ENERGY_CONVENTION, R0_NM
from .scene import Scene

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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".")
    try:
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


def versions() -> dict:
    import casadi
    from . import __version__
    return {"casmem": __version__, "casadi": casadi.__version__, "ipopt": ipopt_version(),
            "numpy": np.__version__, "python": platform.python_version()}


_IPOPT_VERSION = None


def ipopt_version() -> str:
    """IPOPT's own banner, read once from a tiny solve's output file."""
    global _IPOPT_VERSION
    if _IPOPT_VERSION is None:
        import casadi as ca
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "ipopt.out")
            x = ca.MX.sym("x")
            s = ca.nlpsol("v", "ipopt", {"x": x, "f": x ** 2},
                          {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                           "ipopt.output_file": out, "ipopt.file_print_level": 1})
            s(x0=1.0)
            text = open(out).read() if os.path.exists(out) else ""
        import re
        m = re.search(r"Ipopt version ([0-9.]+)", text)
        _IPOPT_VERSION = m.group(1) if m else "unknown"
    return _IPOPT_VERSION


class RunWriter:
    """The run directory: summary.csv, profiles.npz, run.json, rewritten atomically per step."""

    def __init__(self, out_dir, scene: Scene, structure, resume: bool = False):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.scene = scene
        self.rows: list[dict] = []
        self.profiles: list[dict] = []
        self.steps_meta: list[dict] = []
        self.folds: list[dict] = []
        self.events: list[str] = []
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

    PROFILE_EVERY = 25   # profiles.npz is re-assembled this often (and at the end)

    def add(self, row: dict, profile: Optional[dict], meta: dict, checkpoint: Optional[dict] = None) -> None:
        """Record one step: its checkpoint file first, then summary.csv and run.json."""
        self.rows.append(row)
        if profile is not None:
            profile = dict(profile, step=row["step"])
            self.profiles.append(profile)
            if checkpoint is not None:
                self.write_checkpoint(row["step"], profile, checkpoint)
        self.steps_meta.append(meta)
        self.flush(profiles=len(self.rows) % self.PROFILE_EVERY == 0)

    def write_checkpoint(self, step: int, profile: dict, data: dict) -> None:
        """Per-step file (profile + NLP warm start): small, atomic, enough to resume."""
        d = self.dir / "checkpoints"
        d.mkdir(exist_ok=True)
        b = io.BytesIO()
        np.savez(b, **{("profile_" + k): v for k, v in profile.items()}, **data)
        atomic_write(d / f"step_{step:05d}.npz", b.getvalue())

    def flush(self, final: bool = False, status: str = "running", profiles: bool = True) -> None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: _fmt(v) for k, v in r.items()})
        atomic_write(self.dir / "summary.csv", buf.getvalue().encode(), durable=final)
        if self.profiles and (profiles or final):
            arrays = {"step": np.array([p["step"] for p in self.profiles])}
            for key in self.profiles[0]:
                if key != "step":
                    arrays[key] = np.stack([p[key] for p in self.profiles])
            b = io.BytesIO()
            (np.savez_compressed if final else np.savez)(b, **arrays)
            atomic_write(self.dir / "profiles.npz", b.getvalue(), durable=final)
        meta = dict(self.meta, status=status, finished=status == "finished",
                    wall_seconds=time.time() - self.started, steps=self.steps_meta,
                    folds=self.folds, events=self.events)
        atomic_write(self.dir / "run.json", json.dumps(meta, indent=1, default=_json_default).encode(), durable=final)


def _fmt(v):
    if isinstance(v, float):
        return "" if not np.isfinite(v) else repr(v)
    return v


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
