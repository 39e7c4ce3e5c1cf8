"""The result contract: every casmem result says whether it succeeded, how, and what to try.

Like scipy's OptimizeResult, each result carries `success` (bool), `status` (a short word from
a fixed table) and `message` (what happened, and what to try when it failed). The public
results are immutable and in physical units:

- `Equilibrium`: one equilibrium shape (casmem.solve, and each step of casmem.scan);
- `Fold`: a turning point of an equilibrium branch (`TracedFold`, `BracketedFold`);
- `Run`: a whole scan (casmem.scan, `casmem run`);
- `SweepResult`: a sweep of scans on a (lambda0, C0) grid (casmem.sweep, `casmem sweep`);
- `CheckReport`: solutions against the shape equations (casmem.check, `casmem check`);
- `FoldCurve`: the curve of folds in (lambda0, coat area) at fixed C0 and its `Cusp`
  (casmem.fold_curve).

Rows (`Run.rows`, `SweepResult.rows`, `CheckReport.rows`) are dicts whose missing values are
None (summary.csv writes an empty field); `to_frame()` gives them as a pandas DataFrame
(`pip install "casmem[pandas]"`).

Energies follow the paper's convention W = k (H - C)^2 with k twice the usual kappa, in kBT.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

# the solvers' results, defined where they are built (the solver layer), part of this contract
from .solvers.outcomes import (FOLD_KEYS, BracketedFold, Cusp, Fold, FoldCurve, FoldCurvePoint,  # noqa: F401
                               StepFlag, Stop, StopReason, TracedFold, flag_text, flags_of)

# status words -> success
SUCCESS = {"ok": True, "acceptable": True, "failed": False,                  # one solve
           "finished": True, "stopped": True, "interrupted": False, "no solution": False,   # a run
           "write failed": False,
           "no successful case": False, "no workers": False,                 # a sweep
           "consistent": True, "far off": False, "unchecked": False,         # a check
           "partial": False}                                                 # a fold curve


def frame(rows, columns=None):
    """rows (dicts) as a pandas DataFrame, `columns` in order (None: the rows' keys): a column of
    numbers and Nones is numeric with NaN, as pandas reads the CSV file of the same rows."""
    try:
        import pandas as pd
    except ImportError:
        raise ImportError("to_frame() needs pandas: pip install pandas (or casmem[pandas])") from None
    df = pd.DataFrame.from_records(list(rows), columns=columns)
    for c in df.columns:
        if df[c].dtype == object and all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
                                         for v in df[c] if v is not None):
            df[c] = pd.to_numeric(df[c])
    return df


@dataclass(frozen=True)
class Equilibrium:
    """One equilibrium in physical units (nm, pN, kBT), arrays ordered from the pole to the edge.

    `tension_pN_per_nm` is the tension field lambda(a) (the local area multipliers) on the same
    points, interpolated linearly from the material nodes where it is computed
    (`node_area_nm2`, `node_tension_pN_per_nm`). `solution` is the dimensionless NLP solution
    (lengths R0 = 20 nm, energies 2 pi k_bare) that warm-starts further solves.
    """
    success: bool
    status: str
    message: str
    parameter: Optional[str]                     # the scanned config key, if any
    value: Optional[float]                       # its value here
    tip_curvature_per_nm: float
    tip_height_nm: float
    neck_radius_nm: Optional[float]              # None: the meridian never turns back (no neck)
    edge_radius_nm: float
    force_pN: Optional[float]                    # the load's amplitude (None without a load)
    energy_kBT: dict                             # total, helfrich, bending_H2, tension, pressure
    area_nm2: np.ndarray = field(repr=False)
    r_nm: np.ndarray = field(repr=False)
    z_nm: np.ndarray = field(repr=False)
    psi: np.ndarray = field(repr=False)
    mean_curvature_per_nm: np.ndarray = field(repr=False)
    spontaneous_curvature_per_nm: np.ndarray = field(repr=False)
    tension_pN_per_nm: np.ndarray = field(repr=False)
    node_area_nm2: np.ndarray = field(repr=False)
    node_tension_pN_per_nm: np.ndarray = field(repr=False)
    branch: str = "stable"
    flags: tuple = ()                            # the StepFlags of its scan step (summary.csv's `flag`)
    iterations: int = 0
    seconds: float = 0.0
    config: dict = field(default_factory=dict, repr=False)
    solution: object = field(default=None, repr=False, compare=False)
    _row: dict = field(default_factory=dict, repr=False, compare=False)
    # output -> its estimated relative error (casmem.solvers.accuracy.OUTPUTS; None: not estimated)
    error_estimate: dict = field(default_factory=dict, repr=False)

    def row(self) -> dict:
        """This equilibrium's summary.csv row (column names carry the units)."""
        return dict(self._row)

    @property
    def scene(self):
        """The scene it solves (casmem.model.scene.Scene of its `config`)."""
        from .model.scene import Scene
        return Scene(self.config)

    @classmethod
    def from_solution(cls, scene, sol, step: int = 0, value=None, flag: str = "",
                      branch: Optional[str] = None, row: Optional[dict] = None) -> "Equilibrium":
        """row: the step's summary row when the walk made one (with its error estimates)."""
        from .io.rows import ESTIMATE_COLUMNS, solution_row
        from .model import energy
        row = dict(row) if row is not None else solution_row(scene, sol, step, value, flag)
        if branch is not None:
            row["branch"] = branch
        errors = {name: (float(row[col]) if row.get(col) not in (None, "") else None)
                  for name, col in ESTIMATE_COLUMNS.items()}
        dim = scene.dimensionless()
        R0, a_unit = dim.R0, 2 * np.pi * dim.R0 ** 2
        ok = sol.success
        neck = sol.neck_radius() if ok else None
        nodes = sol.alpha_nodes[1:]
        tension = np.interp(sol.alpha, nodes, sol.tension) * dim.tension_unit_pN_per_nm
        return cls(
            success=ok, status=sol.status, message=sol.message, parameter=scene.get("scan.parameter"),
            value=value, tip_curvature_per_nm=sol.tip_curvature / R0 if ok else float("nan"),
            tip_height_nm=sol.tip_height * R0 if ok else float("nan"),
            neck_radius_nm=None if neck is None else neck * R0,
            edge_radius_nm=sol.edge_radius * R0 if ok else float("nan"),
            force_pN=row["force_pN"],
            energy_kBT={k: float(energy.to_kBT(sol.energies[k], dim, scene.kbt)) for k in energy.TERMS},
            area_nm2=sol.alpha * a_unit, r_nm=sol.x * R0, z_nm=sol.y * R0, psi=sol.psi.copy(),
            mean_curvature_per_nm=sol.h / R0, spontaneous_curvature_per_nm=sol.c / R0,
            tension_pN_per_nm=tension, node_area_nm2=nodes * a_unit,
            node_tension_pN_per_nm=sol.tension * dim.tension_unit_pN_per_nm,
            branch=row["branch"] or ("stable" if ok else ""), flags=flags_of(flag), iterations=sol.iterations,
            seconds=sol.seconds, config=scene.cfg, solution=sol, _row=row, error_estimate=errors)


@dataclass(frozen=True)
class Run:
    """A scan: its summary rows, its equilibria and folds, and how it ended.

    status: finished (the scan's last value), stopped (a stop rule fired, e.g. the neck),
    interrupted (Ctrl-C; the finished steps are kept), no solution (nothing converged), write
    failed (e.g. a full disk; the steps recorded before stay whole, --resume continues).
    `stop`: the stop rule that ended it (its reason and message; `stopped_by` is the message, or
    ""); `already_finished`: a resumed run that had finished before (nothing was solved).
    """
    success: bool
    status: str
    message: str
    rows: list = field(repr=False)
    equilibria: list = field(repr=False)
    folds: list
    stopped_by: str
    config: dict = field(repr=False)
    out: Optional[Path] = None
    wall_seconds: float = 0.0
    events: list = field(default_factory=list, repr=False)
    barriers: list = field(default_factory=list, repr=False)
    plots: list = field(default_factory=list, repr=False)      # paths of the plots written
    reloaded_steps: int = 0          # of `equilibria`, those reloaded from the run resumed (not solved now)
    planned_steps: Optional[int] = None   # the scan's values (None: a trace, whose points are not planned)
    stop: Optional[Stop] = None
    already_finished: bool = False

    @property
    def n_converged(self) -> int:
        """How many steps converged."""
        return sum(e.success for e in self.equilibria)

    def to_frame(self):
        """The summary rows as a pandas DataFrame (summary.csv's columns; needs pandas)."""
        from .io.rows import SUMMARY_COLUMNS
        return frame(self.rows, SUMMARY_COLUMNS)

    @property
    def head(self) -> str:
        """How the scan ended, in words (the start of `message` and of the CLI's summary line)."""
        return run_head(self.status, len(self.equilibria), self.n_converged, self.planned_steps,
                        self.reloaded_steps)

    @property
    def solve_seconds(self) -> float:
        """The solves of this run (a resumed run's reloaded steps were solved before it), the
        time `wall_seconds` also counts."""
        return float(sum(e.seconds for e in self.equilibria[self.reloaded_steps:]))


def run_head(status: str, steps: int, converged: int, planned: Optional[int], reloaded: int = 0) -> str:
    """Steps done (of those planned, when interrupted), converged, and how many of them a resumed
    run reloaded; never an all-is-well head for a run whose steps are not all on disk."""
    if status == "interrupted":
        done = (f"interrupted after {steps} of {planned} steps" if planned is not None
                else f"interrupted after {steps} traced points")
        text = f"{done}: {converged} converged"
    elif status == "write failed":      # solved, but not every step is on disk
        text = f"write failed after {steps} steps ({converged} converged; what was written is kept)"
    else:
        text = f"{converged}/{steps} solutions converged"
    if reloaded:
        text += f" ({reloaded} reloaded from the resumed run, {steps - reloaded} solved in this run)"
    return text


@dataclass(frozen=True)
class SweepResult:
    """A sweep (casmem.sweep): one record per finished case (case.json's contents, in grid
    order) and the fold curves' rows (sweep.fold_curves); a vesicle sweep's transition lines
    between its sweep.branches (lines.csv's rows) and fold lines (fold_lines.csv's rows).

    status: finished, no successful case (every case failed), no workers (none could be
    started), interrupted (the finished cases are kept; run it again to finish), write failed.
    `rows` are sweep.csv's rows (None where a value is missing); `computed` cases ran now,
    `skipped` were finished before.
    """
    success: bool
    status: str
    message: str
    out: Path
    records: tuple = field(repr=False)
    computed: int = 0
    skipped: int = 0
    wall_seconds: float = 0.0
    plots: tuple = field(default=(), repr=False)
    cusps: tuple = field(default=(), repr=False)      # the fold curves' rows (cusps.csv)
    rows: tuple = field(default=(), repr=False)
    lines: tuple = field(default=(), repr=False)      # a vesicle sweep's transition lines (lines.csv)
    fold_lines: tuple = field(default=(), repr=False)  # and fold lines (fold_lines.csv)

    def to_frame(self):
        """sweep.csv's rows as a pandas DataFrame (needs pandas)."""
        return frame(self.rows, None)


@dataclass(frozen=True)
class CheckReport:
    """What `casmem check` found: one row per solution (casmem.verify.check.RUN_COLUMNS, or
    casmem.verify.meridian.EXTERNAL_COLUMNS for an external meridian).

    status: consistent (nothing far off), far off, or unchecked (an external meridian that
    casmem had no solution to compare with); exit_code: 0, 1, 3 as the CLI returns them (2 is
    bad input: CheckError). A run's rows may be unchecked one by one (solve_bvp failed there)
    without making the whole check unchecked.
    """
    success: bool
    status: str
    message: str
    rows: tuple = field(repr=False)
    csv_path: Optional[Path] = None
    json_path: Optional[Path] = None

    @property
    def exit_code(self) -> int:
        return {"consistent": 0, "far off": 1}.get(self.status, 3)

    def to_frame(self):
        """The rows as a pandas DataFrame (needs pandas)."""
        return frame(self.rows, None)
