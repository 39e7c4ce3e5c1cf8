"""casmem sweep: a grid of (lambda0, C0) cases, each the config's scan, run in parallel.

Every case is an ordinary continuation run (`Continuation` + `RunWriter`) in its own
directory `cases/<tension>_<c0>/`, plus a `case.json` with its classification,
written atomically when the case ends. A complete `case.json` whose config matches
is skipped on restart; a case that raises or fails is recorded and the sweep goes on.
Cases run through joblib (loky processes by default; any joblib backend, e.g. dask
on a cluster, since each case only needs the shared output directory).

Classification of a coat-growth case (the paper's phase diagram, Fig. 5):
- closed: the neck stop rule fired, no significant fold on the way;
- snapthrough: a fold whose jump raises H(0) by at least SIGNIFICANT_JUMP * |C0|;
- open: the scan reached its last value with neither;
- failed: nothing converged, three steps in a row failed, the last value could not be
  reached, or the case raised.
"""
from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..model import config as cfgmod
from ..model.physics import vesiculation_number
from ..model.scene import grid

# A fold counts as a snapthrough when H(0) rises across the jump by at least this
# fraction of C0. Measured: real snapthroughs jump by 0.3-0.6 C0; the fold test's
# false alarm in the last step of a fast neck closure (the neck radius goes like a
# square root of the remaining area, so the tip-height change does not halve under
# bisection) changes H(0) by ~1e-4 C0. 5% is also the continuation's own H(0) scale.
SIGNIFICANT_JUMP = 0.05
# Away from the transition band the classification must follow Ves = 1.
VES_BAND = (0.5, 2.0)
CLASSES = ("closed", "snapthrough", "open", "failed")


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
    c = {k: v for k, v in cfg.items() if k not in ("name", "output", "sweep")}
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


def plan(cfg: dict, out, overrides: Optional[dict] = None) -> list[Case]:
    """Every case of the sweep, validated before any solve.

    `overrides` maps a case name to extra dotted keys for that case only (Python API).
    """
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


# --------------------------------------------------------------------- one case
def run_case(case: Case) -> dict:
    """Run one case and write its case.json (in the worker). Never raises on a failure."""
    t0 = time.perf_counter()
    d = Path(case.dir)
    d.mkdir(parents=True, exist_ok=True)
    rec = base_record(case)
    try:
        rec.update(_solve_case(case))
    except Exception as exc:   # recorded, the sweep goes on (KeyboardInterrupt is not caught)
        rec.update(status="failed", classification="failed",
                   reason="the case raised an exception",
                   error=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=8))
    rec["wall_seconds"] = time.perf_counter() - t0
    rec["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    rec["complete"] = True
    from ..io.atomic import atomic_write
    from ..io.provenance import json_default
    atomic_write(d / "case.json", json.dumps(rec, indent=1, default=json_default).encode(), durable=True)
    return rec


def base_record(case: Case) -> dict:
    c = case.cfg
    k = c["membrane"]["bending_rigidity"]
    return {
        "casmem_sweep_case": 1, "complete": False, "case": case.name, "index": list(case.index),
        "tension_pN_per_nm": case.tension, "spontaneous_curvature_per_nm": case.c0,
        "vesiculation_number": vesiculation_number(case.c0, k, case.tension),
        "bending_rigidity_pN_nm": k, "patch_radius_nm": c["membrane"]["patch_radius"],
        "scan": {key: c["scan"][key] for key in ("parameter", "start", "stop", "steps", "spacing")},
        "neck_stop_nm": c["scan"]["stop_when"]["neck_radius_below"],
        "run_dir": str(Path("cases") / case.name), "config_hash": case.hash,
        "status": "", "classification": "", "reason": "", "error": None, "warnings": [],
        "folds": [], "final": None, "tip_curvature_path": None, "stopped_by": "",
        "steps": 0, "converged_steps": 0, "failed_steps": 0, "ipopt_seconds": 0.0,
    }


def _solve_case(case: Case) -> dict:
    from ..solvers.continuation import Continuation
    from ..io.rundir import RunWriter
    from ..model.scene import Scene

    scene = Scene(case.cfg)
    writer = RunWriter(case.dir, scene, scene.structure())
    cont = Continuation(scene, writer=writer, progress=False)
    try:
        cont.run()
    except Exception:
        writer.flush(final=True, status="error")
        raise
    if cont.stopped_by:
        writer.events.append(f"stopped: {cont.stopped_by}")
    writer.flush(final=True, status="finished")
    if case.plots:
        from ..io.plots import plot_run
        plot_run(case.dir)
    converged = [s.solution.converged for s in cont.steps]
    out = summarize(writer.rows, converged, [f.as_dict() for f in cont.folds], cont.stopped_by, case.c0)
    out["ipopt_seconds"] = float(sum(s.solution.seconds for s in cont.steps))
    return out


def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def significant(fold: dict, c0: float) -> bool:
    """Does this fold's jump raise H(0) by at least SIGNIFICANT_JUMP |C0| (a snapthrough)?"""
    if c0 == 0.0:
        return False
    jump = fold["tip_curvature_after_per_nm"] - fold["tip_curvature_before_per_nm"]
    return math.copysign(1.0, c0) * jump >= SIGNIFICANT_JUMP * abs(c0)


def summarize(rows: list[dict], converged: list[bool], folds: list[dict], stopped_by: str, c0: float) -> dict:
    """Classification and summary from a finished continuation (its summary rows)."""
    ok = [r for r, c in zip(rows, converged) if c]
    folds = [dict(f, tip_curvature_jump_per_nm=f["tip_curvature_after_per_nm"] - f["tip_curvature_before_per_nm"],
                  significant=significant(f, c0)) for f in folds]
    n_sig = sum(f["significant"] for f in folds)
    out = {"folds": folds, "stopped_by": stopped_by, "steps": len(rows), "converged_steps": len(ok),
           "failed_steps": len(rows) - len(ok), "status": "ok", "error": None, "warnings": []}
    warn = out["warnings"]
    if ok:
        last = ok[-1]
        out["final"] = {"coat_area_nm2": _num(last["coat_area_nm2"]), "scan_value": _num(last["scan_value"]),
                        "neck_radius_nm": _num(last["neck_radius_nm"]),
                        "tip_curvature_per_nm": _num(last["tip_curvature_per_nm"]),
                        "tip_height_nm": _num(last["tip_height_nm"]),
                        "energy_total_kBT": _num(last["energy_total_kBT"])}
        h = np.array([_num(r["tip_curvature_per_nm"]) for r in ok], float)
        a = np.array([_num(r["coat_area_nm2"]) for r in ok], float)
        dh = np.abs(np.diff(h))
        big = int(np.argmax(dh)) if dh.size else None
        out["tip_curvature_path"] = {
            "first": h[0], "last": h[-1], "min": float(h.min()), "max": float(h.max()),
            "largest_step_change": None if big is None else float(dh[big]),
            "largest_step_at_coat_area_nm2": None if big is None else [a[big], a[big + 1]]}
        negative = [r for r in ok if (_num(r["neck_radius_nm"]) or 0.0) < 0.0]
        if negative:
            warn.append(f"{len(negative)} solution(s) with a negative neck radius (the meridian crosses the "
                        f"axis: self-intersecting, unphysical), first at coat area "
                        f"{_num(negative[0]['coat_area_nm2']):.6g} nm^2")
    ignored = [f for f in folds if not f["significant"]]
    if ignored:
        warn.append(f"{len(ignored)} fold(s) ignored: the H(0) jump is below {SIGNIFICANT_JUMP:g} |C0| "
                    f"(a fast neck closure, not a snapthrough)")
    if len(rows) > len(ok):
        warn.append(f"{len(rows) - len(ok)} failed step(s); the scan went on from the last good solution")

    closed = stopped_by.startswith("neck")
    if not ok:
        msg = rows[0]["message"] if rows else "no steps"
        cls, reason = "failed", f"no step converged: {msg}"
    elif stopped_by.startswith("3 consecutive"):
        cls, reason = "failed", (f"{stopped_by}: {rows[-1]['message']}; try more scan.steps, "
                                 "solver.max_halvings or solver.max_iter")
    elif n_sig:
        cls = "snapthrough"
        f = next(f for f in folds if f["significant"])
        reason = (f"fold between {f['value_last_on_branch']:.6g} and {f['value_first_after_jump']:.6g}: "
                  f"H(0) {f['tip_curvature_before_per_nm']:.4g} -> {f['tip_curvature_after_per_nm']:.4g} 1/nm"
                  + ("; then the neck closed" if closed else "; the neck did not close"))
    elif closed:
        cls, reason = "closed", stopped_by
    elif converged[-1]:
        cls, reason = "open", "the scan reached its last value without a neck closure or a fold"
        neck = out["final"]["neck_radius_nm"]
        if neck is not None:
            reason += f" (an Omega bud, neck {neck:.3g} nm, not closed to the threshold)"
    else:
        cls, reason = "failed", f"the scan's last value did not converge: {rows[-1]['message']}"
    if cls == "failed":
        out["status"] = "failed"
        out["error"] = reason
    out["classification"], out["reason"] = cls, reason
    return out


def load_record(case: Case) -> Optional[dict]:
    """The case's finished record if it is complete and for the same config, else None."""
    p = Path(case.dir) / "case.json"
    try:
        rec = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("complete") is not True or rec.get("config_hash") != case.hash:
        return None
    return rec


# --------------------------------------------------------------------- the sweep
@dataclass
class SweepResult:
    out: Path
    records: list
    computed: int
    skipped: int
    wall_seconds: float
    status: str
    plots: list


def _dask_client():
    """The running dask.distributed Client, or one connected to DASK_SCHEDULER_ADDRESS."""
    try:
        import dask
        from distributed import Client, get_client
    except ImportError:
        raise cfgmod.ConfigError("sweep.backend: dask needs dask.distributed (pip install 'dask[distributed]')") from None
    try:
        return get_client()
    except ValueError:
        address = dask.config.get("scheduler-address", None)   # env DASK_SCHEDULER_ADDRESS
        if not address:
            raise cfgmod.ConfigError("sweep.backend: dask needs a scheduler; start one (dask scheduler, "
                                     "dask worker ...) and set DASK_SCHEDULER_ADDRESS=tcp://host:8786, or create "
                                     "a dask.distributed.Client before run_sweep") from None
        return Client(address)


def _parallel(cases, workers, backend):
    """Yield records as cases finish (any order)."""
    if backend == "sequential" or (workers == 1 and backend in ("loky", "multiprocessing", "threading")):
        for c in cases:
            yield run_case(c)
        return
    from joblib import Parallel, delayed
    if backend == "dask":
        _dask_client()     # joblib's dask backend uses the default client
    kw = {} if backend is None else {"backend": backend}
    yield from Parallel(n_jobs=workers, return_as="generator_unordered", **kw)(
        delayed(run_case)(c) for c in cases)


def run_sweep(cfg: dict, out, workers: Optional[int] = None, backend: Optional[str] = "config",
              retry_failed: bool = False, overrides: Optional[dict] = None, plots: bool = True,
              log: Callable[[str], None] = None) -> SweepResult:
    """Run (or finish) the sweep of a resolved config into `out`.

    `backend` "config" takes sweep.backend; None uses the active joblib.parallel_backend
    (e.g. inside `with joblib.parallel_backend("dask"):`).
    """
    log = log or (lambda s: print(s, flush=True))
    out = Path(out)
    cases = plan(cfg, out, overrides)          # ConfigError before any solve
    workers = cfg["sweep"]["workers"] if workers is None else workers
    backend = cfg["sweep"]["backend"] if backend == "config" else backend
    out.mkdir(parents=True, exist_ok=True)
    records, todo = {}, []
    for c in cases:
        rec = load_record(c)
        if rec is not None and not (retry_failed and rec["classification"] == "failed"):
            records[c.name] = rec
        else:
            todo.append(c)
    skipped = len(records)
    nt, nc = cfg["sweep"]["tension"]["steps"], cfg["sweep"]["spontaneous_curvature"]["steps"]
    log(f"sweep: {len(cases)} cases ({nt} tensions x {nc} C0), {skipped} finished earlier (skipped), "
        f"{len(todo)} to compute with {workers} worker(s), backend {backend or 'active joblib'} -> {out}")
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    status, computed = "finished", 0
    try:
        for rec in _parallel(todo, workers, backend):
            computed += 1
            records[rec["case"]] = rec
            log(f"[{computed}/{len(todo)}] {_line(rec)}")
            write_table(out, _ordered(cases, records))
    except KeyboardInterrupt:
        status = "interrupted"
        log(f"interrupted: {computed} case(s) finished in this run are kept; rerun to finish the rest")
    wall = time.perf_counter() - t0
    recs = _ordered(cases, records)
    write_table(out, recs)
    write_provenance(out, cfg, recs, dict(started=started, wall_seconds=wall, computed=computed,
                                          skipped=skipped, workers=workers, backend=backend, status=status))
    made = []
    if plots and recs:
        from ..sweeps.plots import plot_sweep
        made = plot_sweep(out, cfg, recs)
    return SweepResult(out, recs, computed, skipped, wall, status, made)


def _ordered(cases, records):
    return [records[c.name] for c in cases if c.name in records]


def _line(rec: dict) -> str:
    fin = rec.get("final") or {}
    area = fin.get("coat_area_nm2")
    s = (f"{rec['case']}: lambda0 {rec['tension_pN_per_nm']:.4g} pN/nm, C0 {rec['spontaneous_curvature_per_nm']:.4g} 1/nm "
         f"(Ves {rec['vesiculation_number']:.3g}) -> {rec['classification']}")
    if area is not None:
        s += f" at coat area {area:.6g} nm^2"
    s += f" in {rec['wall_seconds']:.1f} s"
    if rec["classification"] == "failed":
        s += f" ({rec['error']})"
    return s


COLUMNS = ["case", "tension_pN_per_nm", "spontaneous_curvature_per_nm", "vesiculation_number",
           "classification", "status", "folds", "significant_folds", "fold_coat_area_nm2",
           "fold_tip_curvature_before_per_nm", "fold_tip_curvature_after_per_nm",
           "final_coat_area_nm2", "final_neck_radius_nm", "final_tip_curvature_per_nm", "final_tip_height_nm",
           "tip_curvature_min_per_nm", "tip_curvature_max_per_nm", "patch_radius_nm", "coat_area_stop_nm2",
           "steps", "failed_steps", "wall_seconds", "ipopt_seconds", "stopped_by", "reason", "error",
           "warnings", "run_dir"]


def table_row(rec: dict) -> dict:
    fin = rec.get("final") or {}
    path = rec.get("tip_curvature_path") or {}
    sig = [f for f in rec.get("folds", []) if f.get("significant")]
    f = sig[0] if sig else {}
    row = {k: rec.get(k, "") for k in COLUMNS}
    row.update({
        "folds": len(rec.get("folds", [])), "significant_folds": len(sig),
        "fold_coat_area_nm2": f.get("value_last_on_branch", ""),
        "fold_tip_curvature_before_per_nm": f.get("tip_curvature_before_per_nm", ""),
        "fold_tip_curvature_after_per_nm": f.get("tip_curvature_after_per_nm", ""),
        "final_coat_area_nm2": fin.get("coat_area_nm2"), "final_neck_radius_nm": fin.get("neck_radius_nm"),
        "final_tip_curvature_per_nm": fin.get("tip_curvature_per_nm"),
        "final_tip_height_nm": fin.get("tip_height_nm"),
        "tip_curvature_min_per_nm": path.get("min"), "tip_curvature_max_per_nm": path.get("max"),
        "coat_area_stop_nm2": rec["scan"]["stop"] if rec["scan"]["parameter"] == "coat.area" else "",
        "warnings": "; ".join(rec.get("warnings", [])), "error": rec.get("error") or "",
    })
    return {k: ("" if v is None else v) for k, v in row.items()}


def write_table(out: Path, recs: list) -> None:
    from ..io.atomic import atomic_write
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in recs:
        w.writerow(table_row(r))
    atomic_write(out / "sweep.csv", buf.getvalue().encode())


def ves_check(recs: list, band=VES_BAND) -> dict:
    """Closed/snapthrough where Ves > band[1], open where Ves < band[0]."""
    agree, disagree, inside = 0, [], 0
    for r in recs:
        v, cls = r["vesiculation_number"], r["classification"]
        if cls == "failed":
            continue
        if band[0] <= v <= band[1]:
            inside += 1
            continue
        want = ("closed", "snapthrough") if v > band[1] else ("open",)
        if cls in want:
            agree += 1
        else:
            disagree.append({"case": r["case"], "ves": v, "classification": cls})
    return {"band": list(band), "outside_band_agree": agree, "outside_band_disagree": disagree,
            "inside_band": inside,
            "inside_band_classes": _counts([r for r in recs if band[0] <= r["vesiculation_number"] <= band[1]])}


def _counts(recs):
    return {c: sum(r["classification"] == c for r in recs) for c in CLASSES}


def write_provenance(out: Path, cfg: dict, recs: list, invocation: dict) -> None:
    from ..io.atomic import atomic_write
    from ..io.provenance import json_default, versions
    p = out / "sweep.json"
    history = []
    try:
        history = json.loads(p.read_text()).get("invocations", [])
    except (OSError, ValueError):
        pass
    history.append(invocation)
    t = axis(cfg, "tension")
    c = axis(cfg, "spontaneous_curvature")
    meta = {
        "casmem_sweep": 1, "config": cfg, "versions": versions(),
        "grid": {"tension_pN_per_nm": t.tolist(), "spontaneous_curvature_per_nm": c.tolist()},
        "cases": len(t) * len(c), "finished_cases": len(recs), "counts": _counts(recs),
        "classification": {
            "closed": "the neck stop rule fired with no significant fold on the way",
            "snapthrough": f"a fold whose jump raised H(0) by >= {SIGNIFICANT_JUMP:g} |C0|",
            "open": "the scan reached its last value without a neck closure or a significant fold",
            "failed": "nothing converged, 3 failed steps in a row, the last value unreachable, or an exception",
            "significant_jump_fraction_of_C0": SIGNIFICANT_JUMP},
        "scaling": ("coat areas x (C_ref/C0)^2, patch radius x C_ref/C0, C_ref = coat.spontaneous_curvature; "
                    "the neck threshold is not scaled") if cfg["sweep"]["scale_with_c0"] else "none",
        "ves_check": ves_check(recs),
        "case_wall_seconds_sum": float(sum(r.get("wall_seconds", 0.0) for r in recs)),
        "invocations": history,
    }
    atomic_write(p, json.dumps(meta, indent=1, default=json_default).encode())


def main_summary(res: SweepResult) -> str:
    counts = _counts(res.records)
    lines = [f"sweep: {res.computed} computed, {res.skipped} skipped in {res.wall_seconds:.1f} s -> {res.out}",
             "  " + ", ".join(f"{k} {v}" for k, v in counts.items())]
    vc = ves_check(res.records)
    lines.append(f"  Ves outside [{vc['band'][0]:g}, {vc['band'][1]:g}]: {vc['outside_band_agree']} agree with "
                 f"Ves = 1, {len(vc['outside_band_disagree'])} disagree"
                 + "".join(f"; {d['case']} (Ves {d['ves']:.3g}) is {d['classification']}"
                           for d in vc["outside_band_disagree"]))
    if res.plots:
        lines.append("  plots: " + ", ".join(p.name for p in res.plots))
    return "\n".join(lines)
