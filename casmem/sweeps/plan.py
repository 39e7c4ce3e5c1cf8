"""The cases of a sweep: the (lambda0, C0) grid (or the grid of sweep.x and sweep.y over any numeric
keys), each case's resolved config and fingerprint."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..model import config as cfgmod
from ..model.scene import grid


@dataclass(frozen=True)
class Case:
    name: str
    index: tuple
    tension: float
    c0: float
    cfg: dict          # the resolved config of this case's run
    dir: str           # absolute run directory
    hash: str          # config fingerprint (without name, output and sweep keys)
    plots: bool = False
    worker_deaths: tuple = ()   # what happened to the worker processes that ran it before (a retry)
    axes: tuple = ()            # ((key, value), ...) of a sweep.x / sweep.y grid (tension, c0 are nan)
    branch: Optional[str] = None   # the sweep.branches label of a vesicle sweep's case (None: no branches)


# --------------------------------------------------------------------- planning
def axis(cfg: dict, which: str) -> np.ndarray:
    a = cfgmod.get(cfg, f"sweep.{which}")
    if a["spacing"] == "log" and (a["start"] <= 0 or a["stop"] <= 0):
        raise cfgmod.ConfigError(f"sweep.{which}.spacing: log needs start and stop > 0 "
                                 f"(got {a['start']:g}, {a['stop']:g})")
    return grid(a["start"], a["stop"], a["steps"], a["spacing"])


def case_name(tension: float, c0: float) -> str:
    return f"{tension:.6g}_{c0:.6g}"


def config_hash(cfg: dict) -> str:
    c = {k: v for k, v in cfgmod.identity(cfg).items() if k not in ("name", "output", "sweep")}
    return hashlib.sha256(json.dumps(c, sort_keys=True).encode()).hexdigest()[:16]


def case_config(cfg: dict, tension: float, c0: float, extra: Optional[dict] = None) -> dict:
    """The resolved config of one case (validated; ConfigError names the case)."""
    ov = {"membrane.tension": float(tension), "coat.spontaneous_curvature": float(c0)}
    c_ref = cfg["coat"]["spontaneous_curvature"]
    par = cfg["scan"]["parameter"]
    if cfg["sweep"]["scale_with_c0"] and c0 != 0.0:
        # Ves is then the only group besides the neck threshold and coat-edge width:
        # bud radius 1/C0, patch and coat sizes all scale together.
        f = abs(c_ref / c0)
        ov["coat.area"] = cfg["coat"]["area"] * f ** 2
        ov["membrane.patch_radius"] = cfg["membrane"]["patch_radius"] * f
        power = {"coat.area": 2, "membrane.patch_radius": 1}.get(par)
        if power:
            ov["scan.start"] = cfg["scan"]["start"] * f ** power
            ov["scan.stop"] = cfg["scan"]["stop"] * f ** power
    ov.update(extra or {})
    try:
        case = cfgmod.resolve(cfg, ov)
    except cfgmod.ConfigError as exc:
        raise cfgmod.ConfigError(f"{exc} (in the sweep case lambda0 = {tension:g} pN/nm, "
                                 f"C0 = {c0:g} 1/nm)") from None
    case["name"] = f"{cfg['name']} [lambda0 {tension:.4g} pN/nm, C0 {c0:.4g} 1/nm]"
    return case


def axes_of(cfg: dict) -> list:
    """[(key, grid), ...] of a sweep.x / sweep.y grid ([] for the (lambda0, C0) grid)."""
    out = []
    for ax in ("x", "y"):
        a = cfg["sweep"][ax]
        if a["key"] is not None:
            out.append((a["key"], grid(a["start"], a["stop"], a["steps"], a["spacing"])))
    return out


def _axes_plan(cfg: dict, root: Path, overrides: dict) -> list[Case]:
    """The cases of a sweep.x (x sweep.y) grid, each the config with those keys set; with
    sweep.branches, each grid point once per branch (its keys set too, its label first in the
    case name: <label>_<values>)."""
    import itertools
    axes = axes_of(cfg)
    branches = cfgmod.branch_overrides(cfg)
    labels = list(branches) or [None]
    cases, seen = [], set()
    for b, label in enumerate(labels):
        for index in itertools.product(*[range(len(g)) for _, g in axes]):
            vals = tuple((key, float(g[i])) for (key, g), i in zip(axes, index))
            name = "_".join(([label] if label else []) + [f"{v:.6g}" for _, v in vals])
            if name in seen:
                raise cfgmod.ConfigError(f"sweep: two grid points print as {name}; use fewer steps")
            seen.add(name)
            ov = {}
            if label is not None:     # (the case's own config carries no branches: it is one)
                ov.update({"sweep.branches": None, "sweep.fold_curves": False, **branches[label]})
            ov.update(vals)
            ov.update(overrides.pop(name, None) or {})
            where = ", ".join(f"{k} = {v:g}" for k, v in vals) + (f", branch {label}" if label else "")
            try:
                cc = cfgmod.resolve(cfg, ov)
            except cfgmod.ConfigError as exc:
                raise cfgmod.ConfigError(f"{exc} (in the sweep case {where})") from None
            shown = ([label] if label else []) + [f"{k} {v:.4g}" for k, v in vals]
            cc["name"] = f"{cfg['name']} [" + ", ".join(shown) + "]"
            cc["output"]["dir"] = str(root / name)
            idx = index if len(index) == 2 else index + (0,)
            cases.append(Case(name, idx + ((b,) if label else ()), float("nan"), float("nan"), cc,
                              str(root / name), config_hash(cc), cfg["sweep"]["case_plots"], axes=vals, branch=label))
    if overrides:
        raise cfgmod.ConfigError(f"sweep overrides: no case named {next(iter(overrides))}; "
                                 f"names look like {cases[0].name}")
    return cases


def plan(cfg: dict, out, overrides: Optional[dict] = None) -> list[Case]:
    """Every case of the sweep, validated before any solve.

    `overrides` maps a case name to extra dotted keys for that case only (Python API).
    """
    if cfg["sweep"]["x"]["key"] is not None:
        return _axes_plan(cfg, Path(out).resolve() / "cases", dict(overrides or {}))
    if cfg.get("geometry") == "vesicle":
        raise cfgmod.ConfigError("sweep.x.key: a vesicle's sweep needs its axes (e.g. sweep.x.key: "
                                 "membrane.spontaneous_curvature); its tension is an output, not a sweep axis")
    par = cfg["scan"]["parameter"]
    if par in ("membrane.tension", "coat.spontaneous_curvature"):
        raise cfgmod.ConfigError(f"scan.parameter: {par} is a sweep axis; scan another key (e.g. coat.area)")
    sw = cfg["sweep"]
    if sw["scale_with_c0"]:
        if cfg["coat"]["spontaneous_curvature"] == 0.0:
            raise cfgmod.ConfigError("sweep.scale_with_c0: needs coat.spontaneous_curvature != 0, the reference "
                                     "C0 at which coat.area, membrane.patch_radius and the scan are given")
        if cfg["load"]["type"] is not None:
            raise cfgmod.ConfigError("sweep.scale_with_c0: not defined for a loaded scene; set it false")
    tensions, c0s = axis(cfg, "tension"), axis(cfg, "spontaneous_curvature")
    root = Path(out).resolve() / "cases"
    overrides = dict(overrides or {})
    cases, seen = [], set()
    for j, c0 in enumerate(c0s):
        for i, t in enumerate(tensions):
            name = case_name(t, c0)
            if name in seen:
                raise cfgmod.ConfigError(f"sweep: two grid points print as {name}; use fewer steps")
            seen.add(name)
            cc = case_config(cfg, t, c0, overrides.pop(name, None))
            cc["output"]["dir"] = str(root / name)
            cases.append(Case(name, (i, j), float(t), float(c0), cc, str(root / name),
                              config_hash(cc), sw["case_plots"]))
    if overrides:
        raise cfgmod.ConfigError(f"sweep overrides: no case named {next(iter(overrides))}; "
                                 f"names look like {cases[0].name}")
    return cases


