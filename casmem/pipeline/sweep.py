"""casmem sweep: a grid of (lambda0, C0) cases, each the config's scan, run in parallel.

Every case is an ordinary run of the config's scan (casmem.pipeline.scene.run_scene: its
scan.method on the mesh solver.accuracy fits) in its own directory
`cases/<tension>_<c0>/`, plus a `case.json` with its classification, written atomically
when the case ends. A complete `case.json` whose config matches is skipped on restart; a
case that raises or fails is recorded and the sweep goes on. Cases run in worker processes
that the sweep survives (casmem.pipeline.pool: a dead worker fails only its case, after one
retry; workers die with the sweep: casmem.pipeline.pool), or through dask on a cluster (each
case only needs the shared output directory), threads, or in this process (sequential).

Classification: casmem.sweeps.classify; the grid and case configs: casmem.sweeps.plan; the
fold curves: casmem.sweeps.cusps (their files: casmem.io.cusps).
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import socket
import time
import traceback
from dataclasses import replace
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from ..io.atomic import reason
from ..model import config as cfgmod
from ..model.physics import vesiculation_number
from ..result import SweepResult
from ..sweeps.classify import SIGNIFICANT_JUMP, counts, summarize, ves_check
from ..sweeps.plan import Case, axes_of, axis, plan


# --------------------------------------------------------------------- one case
def run_case(case: Case) -> dict:
    """Run one case and write its case.json (in the worker). Never raises on a failure; a case
    folder that another writer holds, or that is not casmem's, is a failed case whose folder is
    left as it is (its record is not written there)."""
    from ..io.atomic import OutputError
    t0 = time.perf_counter()
    rec = base_record(case)
    try:
        folder = claim_case(case)
    except OutputError as exc:
        rec.update(status="failed", classification="failed", reason="the case folder could not be claimed",
                   error=str(exc))
        return stamp(rec, time.perf_counter() - t0)
    with folder:
        try:
            rec.update(_solve_case(case, folder))
        except Exception as exc:   # recorded, the sweep goes on (KeyboardInterrupt is not caught)
            rec.update(status="failed", classification="failed",
                       reason="the case raised an exception",
                       error=f"{type(exc).__name__}: {exc}",
                       traceback=traceback.format_exc(limit=8))
        for why in case.worker_deaths:
            rec["warnings"] = list(rec["warnings"]) + [f"retried in a new worker: its first worker process {why}"]
        return write_record(case, rec, time.perf_counter() - t0)


def claim_case(case: Case):
    """The case folder, held (casmem.io.folder): a run's files, case.json, and the plots later."""
    from ..io.folder import Folder
    from ..io.rundir import CASE_NAMES, PLOT_NAMES
    return Folder.claim(case.dir, "case", CASE_NAMES, later=PLOT_NAMES if case.plots else None,
                        what="the case folder")


def stamp(rec: dict, seconds: float) -> dict:
    """The record's time, host and process."""
    rec["wall_seconds"] = seconds
    rec["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    rec["host"], rec["process_id"] = socket.gethostname(), os.getpid()     # where it ran
    return rec


def write_record(case: Case, rec: dict, seconds: float) -> dict:
    """Complete the record (time, host, process) and write case.json atomically, into the case
    folder its caller holds."""
    from ..io.atomic import atomic_write
    from ..io.provenance import json_default
    stamp(rec, seconds)
    rec["complete"] = True
    atomic_write(Path(case.dir) / "case.json", json.dumps(rec, indent=1, default=json_default).encode(),
                 durable=True)
    return rec


def lost_record(case: Case, why: str, persist: bool = True) -> dict:
    """The record of a case whose worker was lost (in the parent): failed, with why. Written
    to case.json when `persist` (a restart then keeps it, --retry-failed runs it again);
    otherwise a restart computes it."""
    rec = base_record(case)
    rec.update(status="failed", classification="failed", reason="the case could not be run to its end",
               error=why)
    if not persist:
        rec.update(wall_seconds=0.0, host=socket.gethostname(), process_id=os.getpid())
        return rec
    from ..io.atomic import OutputError
    try:
        folder = claim_case(case)        # its worker is gone, and the worker's lock with it
    except OutputError as exc:           # held by another process, or not casmem's: not written there
        rec["warnings"] = [f"case.json not written: {exc}"]
        return stamp(rec, 0.0)
    with folder:
        return write_record(case, rec, 0.0)


def base_record(case: Case) -> dict:
    c = case.cfg
    k = c["membrane"]["bending_rigidity"]
    axes = {"axes": dict(case.axes)} if case.axes else {}     # a sweep.x / sweep.y grid: no (lambda0, C0)
    if case.branch is not None:                               # a vesicle sweep's sweep.branches label
        axes["branch"] = case.branch
    return {
        "casmem_sweep_case": 1, "complete": False, "case": case.name, "index": list(case.index), **axes,
        "edge_tension_pN_per_nm": None if case.axes else case.tension,
        "spontaneous_curvature_per_nm": None if case.axes else case.c0,
        "vesiculation_number": None if case.axes else vesiculation_number(case.c0, k, case.tension),
        "bending_rigidity_pN_nm": k, "patch_radius_nm": c["membrane"]["patch_radius"],
        "scan": {key: c["scan"][key] for key in ("parameter", "start", "stop", "steps", "spacing")},
        "neck_stop_nm": c["scan"]["stop_when"]["neck_radius_below"],
        "run_dir": str(Path("cases") / case.name), "config_hash": case.hash,
        "status": "", "classification": "", "reason": "", "error": None, "warnings": [],
        "folds": [], "bistable": None, "final": None, "tip_curvature_path": None, "stopped_by": "",
        "steps": 0, "converged_steps": 0, "failed_steps": 0, "ipopt_seconds": 0.0,
        "worker_deaths": list(case.worker_deaths),
    }


def _solve_case(case: Case, folder) -> dict:
    """The case's scan as `casmem run` runs it (casmem.pipeline.scene.run_scene), into its run
    directory (`folder`, held by run_case), summarized for the classification. An interrupted
    case (no complete case.json) continues from its step records; a run of another config there
    is started over."""
    from ..model.scene import Scene
    from .scene import InProcessPlots, run_scene
    run = run_scene(Scene(case.cfg), case.dir, folder=folder, resume=not _complete(case),
                    plots=InProcessPlots() if case.plots else None, restart_other=True)
    if run.status in ("interrupted",):
        raise KeyboardInterrupt
    if run.status == "write failed":
        raise OSError(run.message)
    c0 = case.cfg["coat"]["spontaneous_curvature"] if case.axes else case.c0    # (a sweep.x grid: the config's)
    out = summarize(run.rows, [e.success for e in run.equilibria], [f.as_dict() for f in run.folds], run.stop,
                    c0, run.barriers, vesicle=case.cfg.get("geometry") == "vesicle")
    out["ipopt_seconds"] = float(sum(e.seconds for e in run.equilibria))
    return out


def _complete(case: Case) -> bool:
    """case.json says the case ended (with whichever config)."""
    try:
        return json.loads((Path(case.dir) / "case.json").read_text()).get("complete") is True
    except (OSError, ValueError, AttributeError):
        return False


def load_record(case: Case) -> Optional[dict]:
    """The case's finished record if it is complete and for the same config, else None."""
    p = Path(case.dir) / "case.json"
    try:
        rec = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if rec.get("complete") is not True or rec.get("config_hash") != case.hash:
        return None
    if "tension_pN_per_nm" in rec:          # a case from before the rename
        rec["edge_tension_pN_per_nm"] = rec.pop("tension_pN_per_nm")
    return rec


# --------------------------------------------------------------------- the sweep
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


def _parallel(jobs, workers, backend, fn=run_case, lost=None, retried=None, label=str, log=None):
    """Yield fn(job) as the jobs finish (any order), at most `workers` at a time (never more
    than there are jobs). A job whose worker is lost yields lost(job, why, persist) instead
    (persist: the job itself lost its worker, so a restart need not run it again):
    loky/multiprocessing run in casmem.pipeline.pool's supervised processes (a dead worker's job
    is retried once, retried(job, reason)); dask reschedules a dead worker's task itself; any
    other joblib backend that fails loses the jobs it had not finished."""
    jobs = list(jobs)
    if not jobs:
        return
    workers = max(1, min(int(workers), len(jobs)))
    if backend == "sequential" or (workers == 1 and backend == "threading"):
        for job in jobs:
            yield fn(job)
        return
    if backend in ("loky", "multiprocessing"):
        from .pool import WorkerPool
        again = retried or (lambda job, why: job)
        with WorkerPool(workers, log) as pool:
            yield from pool.imap_unordered(
                fn, jobs, lambda job, why: lost(again(job, why), f"its worker process died, and the new worker it was "
                                                                 f"retried in {why}", True), retried, label)
        return
    if backend == "dask":
        yield from _dask(jobs, fn, lost)
        return
    yield from _joblib(jobs, workers, backend, fn, lost)


def _dask(jobs, fn, lost):
    """The jobs as tasks of the dask.distributed client (_dask_client); a task that fails in
    dask (a worker that died more often than distributed.scheduler.allowed-failures) loses
    its job only."""
    from distributed import as_completed
    client = _dask_client()
    futures = {client.submit(fn, job, pure=False): job for job in jobs}
    try:
        for fut in as_completed(list(futures)):
            try:
                res = fut.result()
            except (OSError, KeyboardInterrupt):
                raise
            except Exception as exc:          # noqa: BLE001 - the task's failure is its job's
                res = lost(futures[fut], f"its dask task failed ({type(exc).__name__}: {exc})", True)
            yield res
    finally:
        client.cancel([f for f in futures if not f.done()])


def _tagged(fn, i, job):
    return i, fn(job)


def _joblib(jobs, workers, backend, fn, lost):
    """threading, or None: the active joblib backend. A backend that fails (e.g. a loky worker
    killed under `with joblib.parallel_backend("loky")`) loses the jobs it had not finished."""
    from joblib import Parallel, delayed
    kw = {} if backend is None else {"backend": backend}
    done = set()
    try:
        for i, res in Parallel(n_jobs=workers, return_as="generator_unordered", **kw)(
                delayed(_tagged)(fn, i, job) for i, job in enumerate(jobs)):
            done.add(i)
            yield res
    except (OSError, KeyboardInterrupt):
        raise
    except Exception as exc:                  # noqa: BLE001 - the backend's failure, not a job's
        why = f"the joblib backend failed before it finished ({type(exc).__name__}: {exc})"
        for i, job in enumerate(jobs):
            if i not in done:
                yield lost(job, why, False)


def run_sweep(cfg: dict, out, workers: Optional[int] = None, backend: Optional[str] = "config",
              retry_failed: bool = False, overrides: Optional[dict] = None, plots: bool = True,
              log: Callable[[str], None] = None, force: bool = False, default_dir: bool = False) -> SweepResult:
    """Run (or finish) the sweep of a resolved config into `out`.

    `workers` and `backend` (default: sweep.workers, sweep.backend) are validated as those keys
    (ConfigError); backend None uses the active joblib.parallel_backend (e.g. inside
    `with joblib.parallel_backend("dask"):`). At most one worker per case to compute.
    status: finished, no successful case (every case failed), no workers (none could be
    started), interrupted, write failed. `out` is claimed for the whole sweep (casmem.io.folder:
    new, empty or a casmem sweep's, else refused unless `force`; a second writer is refused);
    `default_dir`: it is results/<name>, refused if it holds another name's sweep.
    """
    from ..io.folder import Folder
    log = log or (lambda s: print(s, flush=True))
    out = Path(out)
    cfg = with_workers(cfg, workers, backend)  # ConfigError before any solve
    workers, backend = cfg["sweep"]["workers"], cfg["sweep"]["backend"]
    cases = plan(cfg, out, overrides)          # ConfigError before any solve
    with Folder.claim(out, "sweep", sweep_names(plots, cfg.get("geometry") == "vesicle"), force=force,
                      name=cfg["name"], same_name=default_dir):   # OutputError before any solve
        return _sweep(cfg, out, cases, workers, backend, retry_failed, plots, log)


def sweep_names(plots: bool, vesicle: bool = False) -> dict:
    """The files a sweep writes in its folder (name -> role in the manifest); a vesicle sweep's
    lines and figures besides."""
    from ..io.folder import SWEEP_FILES, SWEEP_PLOTS, VESICLE_SWEEP_FILES, VESICLE_SWEEP_PLOTS
    files = SWEEP_FILES + (VESICLE_SWEEP_FILES if vesicle else ())
    figs = SWEEP_PLOTS + (tuple(n for n in VESICLE_SWEEP_PLOTS if n not in SWEEP_PLOTS) if vesicle else ())
    return {**{n: "sweep" for n in files}, **({n: "plot" for n in figs} if plots else {})}


def _sweep(cfg, out, cases, workers, backend, retry_failed, plots, log) -> SweepResult:
    records, todo = _finished_records(cases, retry_failed)
    skipped = len(records)
    used = min(workers, len(todo)) if backend != "dask" else workers
    nt, nc = cfg["sweep"]["tension"]["steps"], cfg["sweep"]["spontaneous_curvature"]["steps"]
    grid_words = f"{nt} tensions x {nc} C0" if not cases or not cases[0].axes else \
        " x ".join(f"{len(g)} {k}" for k, g in axes_of(cfg))
    nb = len(cfg["sweep"].get("branches") or {})
    if nb:
        grid_words += f" x {nb} branches"
    log(f"sweep: {len(cases)} cases ({grid_words}), {skipped} finished earlier (skipped), "
        f"{len(todo)} to compute with {used} worker(s), backend {backend or 'active joblib'} -> {out}")
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    status, computed = _compute_cases(out, cases, todo, records, workers, backend, log)
    recs = _ordered(cases, records)
    cusp_rows, t_cases = [], time.perf_counter() - t0
    vesicle = cfg.get("geometry") == "vesicle"
    if status == "finished" and not vesicle:
        cusp_rows, status = _fold_curves(cfg, out, recs, workers, backend, log)
    fold_rows = []
    if status == "finished" and vesicle:
        fold_rows, status = _fold_lines(cfg, out, cases, records, workers, backend, log)
    if status == "finished" and not any(r["classification"] != "failed" for r in recs):
        status = "no successful case"
    wall = time.perf_counter() - t0
    info = dict(started=started, wall_seconds=wall, cases_seconds=t_cases, fold_curves_seconds=wall - t_cases,
                computed=computed, skipped=skipped, workers=used, backend=backend, status=status)
    made, status = _write_sweep(out, cfg, recs, cusp_rows, info, plots, log)
    line_rows = []
    if vesicle:
        line_rows, more, status = _write_vesicle(out, cfg, recs, fold_rows, plots, status, log)
        made = made + more
    tally = ", ".join(f"{k} {v}" for k, v in counts(recs).items())
    from ..result import SUCCESS
    return SweepResult(success=SUCCESS[status], status=status,
                       message=f"{status}: {computed} computed, {skipped} skipped; {tally}", out=out,
                       records=tuple(recs), computed=computed, skipped=skipped, wall_seconds=wall, plots=tuple(made),
                       cusps=tuple(cusp_rows), rows=tuple(table_row(r) for r in recs), lines=tuple(line_rows),
                       fold_lines=tuple(fold_rows))


def with_workers(cfg: dict, workers=None, backend="config") -> dict:
    """cfg with sweep.workers / sweep.backend set to the arguments given (validated like the
    config's keys: ConfigError names the argument)."""
    ov = {}
    if workers is not None:
        ov["sweep.workers"] = workers
    if backend != "config":
        ov["sweep.backend"] = backend
    if not ov:
        return cfg
    for key, value in ov.items():
        try:
            cfg = cfgmod.resolve(cfg, {key: value})
        except cfgmod.ConfigError as exc:
            raise cfgmod.ConfigError(f"{key.split('.')[1]}={value!r}: {exc}") from None
    return cfg


def _finished_records(cases: list, retry_failed: bool):
    """({name: record} of the cases finished earlier with this config, the cases to compute)."""
    records, todo = {}, []
    for c in cases:
        rec = load_record(c)
        if rec is not None and not (retry_failed and rec["classification"] == "failed"):
            records[c.name] = rec
        else:
            todo.append(c)
    return records, todo


def _retried(case: Case, reason: str) -> Case:
    return replace(case, worker_deaths=case.worker_deaths + (reason,))


def _compute_cases(out: Path, cases: list, todo: list, records: dict, workers, backend, log):
    """Run the cases of todo into records, rewriting sweep.csv after each; (status, computed).
    An interrupt, a failed write or workers that cannot start end the loop with what is
    finished kept."""
    from .pool import WorkersUnavailable
    computed = 0
    try:
        for rec in _parallel(todo, workers, backend, run_case, lost_record, _retried,
                             lambda c: f"case {c.name}", log):
            computed += 1
            records[rec["case"]] = rec
            log(f"[{computed}/{len(todo)}] {_line(rec)}")
            write_table(out, _ordered(cases, records))
    except KeyboardInterrupt:
        log(f"interrupted: {computed} case(s) finished in this run are kept; rerun to finish the rest")
        return "interrupted", computed
    except WorkersUnavailable as exc:
        log(f"casmem sweep: {exc}; {computed} case(s) finished in this run are kept; "
            f"--backend sequential runs the cases in this process")
        return "no workers", computed
    except OSError as exc:      # a full disk in a case or the table: what is written stays whole
        log(f"casmem sweep: writing in {out} failed ({reason(exc)}): {computed} case(s) finished in this "
            f"run are kept; free space and rerun to finish the rest")
        return "write failed", computed
    return "finished", computed


def _fold_curves(cfg: dict, out: Path, recs: list, workers, backend, log):
    """(the fold curves' rows when sweep.fold_curves asks for them, the sweep's status)."""
    from ..sweeps.cusps import fold_curves_wanted, lost_cusp
    from .pool import WorkersUnavailable
    if not fold_curves_wanted(cfg):
        return [], "finished"
    try:
        return run_cusps(cfg, out, recs, lambda fn, jobs: _parallel(
            jobs, workers, backend, fn, lambda job, why, persist: lost_cusp(job, why),
            label=lambda j: f"the fold curve at C0 {j.c0:g} 1/nm", log=log), log), "finished"
    except KeyboardInterrupt:
        log("interrupted in the fold curves: the cases are kept; rerun to finish the fold curves")
        return [], "interrupted"
    except WorkersUnavailable as exc:
        log(f"casmem sweep: {exc}; the cases are kept; --backend sequential runs the fold curves in this process")
        return [], "no workers"
    except OSError as exc:
        log(f"casmem sweep: writing the fold curves in {out} failed ({reason(exc)})")
        return [], "write failed"


def run_cusps(cfg: dict, out, recs: list, parallel, log) -> list:
    """Every job of the sweep, reusing the rows of an earlier run with the same job hash;
    writes cusps.csv and cusps.json. `parallel(fn, jobs)` yields results as they finish."""
    from ..io.cusps import load_cusps, write_cusps
    from ..sweeps.cusps import plan_cusps, run_cusp
    jobs = plan_cusps(cfg, recs)
    old = {r.get("hash"): r for r in load_cusps(out) if r.get("status") in ("ok", "partial")}
    rows = {j.c0: old[j.hash] for j in jobs if j.hash in old}
    todo = [j for j in jobs if j.c0 not in rows]
    if jobs:
        log(f"fold curves: {len(jobs)} C0 values, {len(rows)} done earlier, {len(todo)} to compute")
    for r in parallel(run_cusp, todo):
        rows[r["spontaneous_curvature_per_nm"]] = r
        log(f"fold curve C0 {r['spontaneous_curvature_per_nm']:.4g} 1/nm: {r['status']} in {r['seconds']:.1f} s "
            f"({r['message']})")
        write_cusps(out, [rows[j.c0] for j in jobs if j.c0 in rows])
    done = [rows[j.c0] for j in jobs if j.c0 in rows]
    if jobs:
        write_cusps(out, done)
    return done


def _fold_lines(cfg: dict, out: Path, cases: list, records: dict, workers, backend, log):
    """(a vesicle sweep's fold lines' rows when sweep.fold_curves asks for them, the sweep's
    status): each traced branch's line (casmem.sweeps.vesicle_folds), reusing an earlier run's
    finished line of the same job hash; failures are rows, the cases are kept."""
    from ..io.vesicle_lines import load_fold_lines, write_fold_lines
    from ..sweeps.vesicle_folds import lost_fold_line, plan_fold_lines, run_fold_line, unplanned
    from .pool import WorkersUnavailable
    jobs = plan_fold_lines(cfg, cases, records)
    if not jobs:
        return [], "finished"
    old = {r.get("hash"): r for r in load_fold_lines(out) if r.get("status") in ("ok", "partial")}
    rows = {j.branch: old[j.hash] for j in jobs if j.hash in old}
    rows.update({j.branch: unplanned(j) for j in jobs if j.branch not in rows and (j.why_not or j.cfg is None)})
    todo = [j for j in jobs if j.branch not in rows]
    log(f"fold lines: {len(jobs)} traced branch(es), {len(rows)} done earlier or nothing to compute, "
        f"{len(todo)} to compute")
    ordered = lambda: [rows[j.branch] for j in jobs if j.branch in rows]
    try:
        for r in _parallel(todo, workers, backend, run_fold_line, lambda job, why, persist: lost_fold_line(job, why),
                           label=lambda j: f"the fold line of branch {j.branch or '(the config)'}", log=log):
            rows[r["branch"]] = r
            log(f"fold line{' of ' + r['branch'] if r['branch'] else ''} from c0 {r['seed_c0']:.4g}: {r['status']} "
                f"in {r['seconds']:.1f} s "
                f"({r['message']})")
            write_fold_lines(out, ordered())
        write_fold_lines(out, ordered())
    except KeyboardInterrupt:
        log("interrupted in the fold lines: the cases are kept; rerun to finish the fold lines")
        return ordered(), "interrupted"
    except WorkersUnavailable as exc:
        log(f"casmem sweep: {exc}; the cases are kept; --backend sequential runs the fold lines in this process")
        return ordered(), "no workers"
    except OSError as exc:
        log(f"casmem sweep: writing the fold lines in {out} failed ({reason(exc)})")
        return ordered(), "write failed"
    return ordered(), "finished"


def _write_vesicle(out: Path, cfg: dict, recs: list, fold_rows: list, plots: bool, status: str, log):
    """A vesicle sweep's transition lines (lines.csv, lines.json: every two branches at the same
    axis values, casmem.sweeps.vesicle_lines) and its figures (phase_diagram.png, branches.png);
    (the lines' rows, the plots made, the status)."""
    from ..io.plots import read_summary
    from ..io.vesicle_lines import write_lines
    from ..sweeps.vesicle_lines import STATUSES, transition_lines

    def rows_of(rec):
        try:
            return read_summary(out / rec["run_dir"])
        except OSError:
            return []
    rows, made = transition_lines(recs, rows_of), []
    try:
        if any(r.get("branch") is not None for r in recs):
            write_lines(out, rows, STATUSES)
        if plots and recs:
            from ..io.sweep_plots import plot_vesicle_sweep
            made = plot_vesicle_sweep(out, cfg, recs, rows, fold_rows, rows_of, log=log)
    except OSError as exc:
        if status != "write failed":
            log(f"casmem sweep: writing in {out} failed ({reason(exc)}); free space and rerun")
        status = "write failed"
    return rows, list(made), status


def _write_sweep(out: Path, cfg: dict, recs: list, cusp_rows: list, info: dict, plots: bool, log):
    """sweep.csv, sweep.json and the plots; (the plots made, the status: "write failed" if a
    write failed)."""
    status, made = info["status"], []
    try:
        write_table(out, recs)
        write_provenance(out, cfg, recs, info)
        if plots and recs and not recs[0].get("axes"):      # (the (lambda0, C0) phase diagram)
            from ..io.sweep_plots import plot_sweep
            made = plot_sweep(out, cfg, recs, cusp_rows, log=log)
    except OSError as exc:
        if status != "write failed":
            log(f"casmem sweep: writing in {out} failed ({reason(exc)}); free space and rerun")
        status = "write failed"
    return made, status


def _ordered(cases, records):
    return [records[c.name] for c in cases if c.name in records]


def _line(rec: dict) -> str:
    fin = rec.get("final") or {}
    area = fin.get("coat_area_nm2")
    if rec.get("axes"):
        return (f"{rec['case']}: " + ", ".join(f"{k} {v:.4g}" for k, v in rec["axes"].items())
                + f" -> {rec['classification']} in {rec['wall_seconds']:.1f} s"
                + (f" ({rec['error']})" if rec["classification"] == "failed" else ""))
    s = (f"{rec['case']}: lambda0 {rec['edge_tension_pN_per_nm']:.4g} pN/nm, C0 {rec['spontaneous_curvature_per_nm']:.4g} 1/nm "
         f"(Ves {rec['vesiculation_number']:.3g}) -> {rec['classification']}")
    if area is not None:
        s += f" at coat area {area:.6g} nm^2"
    s += f" in {rec['wall_seconds']:.1f} s"
    if rec["classification"] == "failed":
        s += f" ({rec['error']})"
    return s


COLUMNS = ["case", "edge_tension_pN_per_nm", "spontaneous_curvature_per_nm", "vesiculation_number",
           "classification", "status", "folds", "significant_folds", "fold_coat_area_nm2",
           "fold_tip_curvature_before_per_nm", "fold_tip_curvature_after_per_nm",
           "open_fold_coat_area_nm2", "closed_fold_coat_area_nm2", "bistable_range_nm2",
           "barrier_total_max_kBT", "barrier_total_min_kBT", "landed_at_coat_area_nm2",
           "final_coat_area_nm2", "final_neck_radius_nm", "final_tip_curvature_per_nm", "final_tip_height_nm",
           "tip_curvature_min_per_nm", "tip_curvature_max_per_nm", "patch_radius_nm", "coat_area_stop_nm2",
           "steps", "failed_steps", "wall_seconds", "ipopt_seconds", "stopped_by", "reason", "error",
           "warnings", "run_dir", "axes"]


def table_row(rec: dict) -> dict:
    """sweep.csv's row of a case record (None where a value is missing: an empty field)."""
    fin = rec.get("final") or {}
    path = rec.get("tip_curvature_path") or {}
    sig = [f for f in rec.get("folds", []) if f.get("significant")]
    f = next((g for g in sig if g.get("value_last_on_branch") is not None), {})   # the one with the jump
    bi = rec.get("bistable") or {}
    row = {k: rec.get(k) for k in COLUMNS}
    row.update({
        "folds": len(rec.get("folds", [])), "significant_folds": len(sig),
        "open_fold_coat_area_nm2": bi.get("open_fold_coat_area_nm2"),
        "closed_fold_coat_area_nm2": bi.get("closed_fold_coat_area_nm2"),
        "bistable_range_nm2": bi.get("range_nm2"),
        "barrier_total_max_kBT": bi.get("barrier_total_max_kBT"),
        "barrier_total_min_kBT": bi.get("barrier_total_min_kBT"),
        "landed_at_coat_area_nm2": bi.get("landed_at_coat_area_nm2"),
        "fold_coat_area_nm2": f.get("value_last_on_branch"),
        "fold_tip_curvature_before_per_nm": f.get("tip_curvature_before_per_nm"),
        "fold_tip_curvature_after_per_nm": f.get("tip_curvature_after_per_nm"),
        "final_coat_area_nm2": fin.get("coat_area_nm2"), "final_neck_radius_nm": fin.get("neck_radius_nm"),
        "final_tip_curvature_per_nm": fin.get("tip_curvature_per_nm"),
        "final_tip_height_nm": fin.get("tip_height_nm"),
        "tip_curvature_min_per_nm": path.get("min"), "tip_curvature_max_per_nm": path.get("max"),
        "coat_area_stop_nm2": rec["scan"]["stop"] if rec["scan"]["parameter"] == "coat.area" else None,
        "warnings": "; ".join(rec.get("warnings", [])), "error": rec.get("error") or None,
        "axes": " ".join(f"{k}={v!r}" for k, v in (rec.get("axes") or {}).items()) or None,
    })
    if rec.get("branch") is not None:       # (a column of a vesicle sweep with sweep.branches only)
        row["branch"] = rec["branch"]
    return row


def write_table(out: Path, recs: list) -> None:
    from ..io.atomic import atomic_write
    buf = io.StringIO()
    branched = any(r.get("branch") is not None for r in recs)      # a vesicle sweep's sweep.branches
    w = csv.DictWriter(buf, fieldnames=COLUMNS + (["branch"] if branched else []), lineterminator="\n")
    w.writeheader()
    for r in recs:
        w.writerow(table_row(r))
    atomic_write(out / "sweep.csv", buf.getvalue().encode())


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
    axes = axes_of(cfg)
    branches = cfg["sweep"].get("branches") or {}
    if axes:
        grid = {k: g.tolist() for k, g in axes}
    else:
        grid = {"edge_tension_pN_per_nm": axis(cfg, "tension").tolist(),
                "spontaneous_curvature_per_nm": axis(cfg, "spontaneous_curvature").tolist()}
    meta = {
        "casmem_sweep": 1, "config": cfg, "versions": versions(),
        "grid": grid, "cases": int(np.prod([len(g) for g in grid.values()])) * max(1, len(branches)),
        **({"branches": branches} if branches else {}), "finished_cases": len(recs),
        "counts": counts(recs),
        "classification": {
            "closed": "the neck stop rule fired with no fold on the way",
            "snapthrough": ("two traced folds with a bistable range: an open-branch fold (maximum of the coat "
                            "area) and a closed-branch fold below it; for an untraced fold (fallback) a jump "
                            f"that raised H(0) by >= {SIGNIFICANT_JUMP:g} |C0|"),
            "open": "the scan reached its last value without a neck closure or a fold",
            "failed": "nothing converged, 3 failed steps in a row, the last value unreachable, or an exception",
            "significant_jump_fraction_of_C0": SIGNIFICANT_JUMP},
        "scaling": ("coat areas x (C_ref/C0)^2, patch radius x C_ref/C0, C_ref = coat.spontaneous_curvature; "
                    "the neck threshold is not scaled") if cfg["sweep"]["scale_with_c0"] else "none",
        "ves_check": ves_check(recs),
        "case_wall_seconds_sum": float(sum(r.get("wall_seconds", 0.0) for r in recs)),
        "invocations": history,
    }
    atomic_write(p, json.dumps(meta, indent=1, default=json_default).encode())


def _g(x) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.4g}"


def main_summary(res: SweepResult) -> str:
    lines = [f"sweep: {res.computed} computed, {res.skipped} skipped in {res.wall_seconds:.1f} s -> {res.out}",
             "  " + ", ".join(f"{k} {v}" for k, v in counts(res.records).items())]
    if res.status == "no successful case":
        lines.append(f"  no case succeeded: every one failed (their errors are in {res.out / 'sweep.csv'})")
    vc = ves_check(res.records)
    if any(r.get("vesiculation_number") is not None for r in res.records):
        lines.append(f"  Ves outside [{vc['band'][0]:g}, {vc['band'][1]:g}]: {vc['outside_band_agree']} agree with "
                     f"Ves = 1, {len(vc['outside_band_disagree'])} disagree"
                     + "".join(f"; {d['case']} (Ves {d['ves']:.3g}) is {d['classification']}"
                               for d in vc["outside_band_disagree"]))
    for r in res.lines:
        lines.append(f"  {r['pair']} at c0 {_g(r['c0'])}: " + (f"v = {r['v']:.5f}, e = {r['e']:.5f}"
                                                              if r["status"] == "crossing" else r["status"])
                     + (f" ({r['note']})" if r.get("note") else ""))
    for r in res.fold_lines:
        lines.append(f"  fold line{' of ' + r['branch'] if r['branch'] else ''} from c0 {_g(r['seed_c0'])} to "
                     f"{_g(r['stop_c0'])}: {r['status']}"
                     + (f", {r['points']} points, v {r['first_v']:.5f} .. {r['last_v']:.5f}"
                        if r.get("first_v") is not None else "")
                     + (f" ({r['message']})" if r["status"] != "ok" else ""))
    for r in res.cusps:
        lines.append(f"  fold curve C0 {r['spontaneous_curvature_per_nm']:.4g} 1/nm: {r['status']}"
                     + (f", bistable for {r['cusp_vesiculation_number']:.4f} > Ves > "
                        f"{r['open_boundary_vesiculation_number']:.4f}" if r["status"] == "ok" else f" ({r['message']})"))
    if res.plots:
        lines.append("  plots: " + ", ".join(p.name for p in res.plots))
    return "\n".join(lines)
