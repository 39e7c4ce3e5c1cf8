"""Sweeps that survive their workers (the pool retries a dead worker's case once; a sweep with
no successful case exits 3; workers that cannot start), and every entry point running a scene
by its scan.method (a sweep and a check of a traced config trace it). A worker killed mid-sweep
and a killed sweep parent: tests/test_data_safety.py."""
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import casmem
from casmem.io.folder import Folder
from casmem.model import config as cfgmod
from casmem.pipeline import sweep as sw
from casmem.pipeline.pool import WorkerPool
from sweep_procs import SWEEP, TIMEOUT, rows, write_config

def test_a_sweep_without_a_successful_case_exits_3(tmp_path):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "casmem", "sweep", str(write_config(tmp_path)), "--out", str(out),
                        "--no-plots", "--backend", "sequential", "--set", "solver.max_iter=1"],
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert p.returncode == 3, p.stdout + p.stderr
    got = rows(out)
    assert len(got) == 4 and {r["classification"] for r in got.values()} == {"failed"}
    assert json.loads((out / "sweep.json").read_text())["invocations"][-1]["status"] == "no successful case"
    assert "Traceback" not in p.stdout + p.stderr


# --- the pool itself: jobs that kill their own worker ---------------------------------------
def job(args):
    """kind "ok": returns; "once": kills its worker on the first attempt; "always": on every one.
    Each attempt leaves a file, so the test counts them."""
    kind, d = args
    n = len(list(Path(d).glob(f"{kind}.*")))
    Path(d, f"{kind}.{n}").write_text(str(os.getpid()))
    if kind == "always" or (kind == "once" and n == 0):
        os.kill(os.getpid(), signal.SIGKILL)
    return kind, os.getpid()


def pool_worker(pid: int) -> bool:
    try:
        return "casmem.pipeline.pool" in open(f"/proc/{pid}/cmdline").read()
    except OSError:
        return False


def test_the_pool_retries_a_dead_workers_job_once_and_then_gives_it_up(tmp_path):
    lines, retried = [], []
    jobs = [("ok", str(tmp_path)), ("once", str(tmp_path)), ("always", str(tmp_path))]
    with WorkerPool(2, lines.append) as pool:
        got = list(pool.imap_unordered(job, jobs, lost=lambda j, why: ("lost", j[0], why),
                                       retried=lambda j, why: retried.append((j[0], why)) or j,
                                       label=lambda j: j[0]))
    ran = {int(p.read_text()) for p in tmp_path.glob("*.*")}             # the workers' pids
    assert len(ran) >= 3 and not [pid for pid in ran if pool_worker(pid)]   # all stopped with the pool
    done = {g[0]: g for g in got}
    assert set(done) == {"ok", "once", "lost"} and len(got) == 3
    assert done["lost"][1] == "always" and "SIGKILL" in done["lost"][2]
    assert lines[-1].startswith("the worker process retrying always")
    # "once" ran twice (the second time in another process), "always" twice, "ok" once
    runs = {k: len(list(tmp_path.glob(f"{k}.*"))) for k in ("ok", "once", "always")}
    assert runs == {"ok": 1, "once": 2, "always": 2}
    assert sorted(k for k, _ in retried) == ["always", "once"] and all("SIGKILL" in w for _, w in retried)
    first, second = (int((tmp_path / f"once.{i}").read_text()) for i in (0, 1))
    assert first != second and done["once"][1] == second
    assert sum("retrying it once" in s for s in lines) == 2


# --- arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize("kw", [{"workers": 0}, {"workers": -1}, {"workers": "2"}, {"workers": True},
                                {"workers": 2.5}, {"backend": "bogus"}, {"backend": 3}])
def test_bad_workers_or_backend_are_config_errors_before_any_solve(tmp_path, kw):
    out = tmp_path / "out"
    with pytest.raises(casmem.ConfigError, match=next(iter(kw))):
        casmem.sweep(SWEEP, out=out, **kw)
    assert not out.exists()


# --- every entry point by the scan.method registry -------------------------------------------
TRACE = {
    "name": "traced snapthrough",
    "membrane": {"tension": 0.02},
    "coat": {"area": 15000, "spontaneous_curvature": 0.02},
    "scan": {"parameter": "coat.area", "start": 15000, "stop": 31416, "steps": 12, "method": "trace",
             "stop_when": {"neck_radius_below": 5}},
    "mesh": {"intervals": 24},
    "sweep": {"tension": {"start": 0.02, "stop": 0.02, "steps": 1},
              "spontaneous_curvature": {"start": 0.02, "stop": 0.02, "steps": 1}},
}


def goes_back(values) -> bool:
    """The scanned value turns back somewhere: a traced S-curve (a continuation only grows)."""
    return bool(np.any(np.diff(np.asarray(values, float)) < 0))


def test_a_sweep_of_a_traced_config_traces_its_cases(tmp_path):
    res = casmem.sweep(TRACE, out=tmp_path / "sw", backend="sequential", plots=False, log=lambda s: None)
    (rec,) = res.records
    summary = list(csv.DictReader(open(tmp_path / "sw" / rec["run_dir"] / "summary.csv")))
    assert goes_back([r["scan_value"] for r in summary])
    assert "unstable" in {r["branch"] for r in summary}
    assert rec["classification"] == "snapthrough" and rec["bistable"]["range_nm2"] > 0


def test_a_check_of_a_traced_config_checks_the_traced_curve(tmp_path):
    cfg = tmp_path / "trace.yaml"
    cfg.write_text(yaml.safe_dump(TRACE))
    rep = casmem.check(cfg, every=30, out=tmp_path / "check.csv")
    assert goes_back([r["scan_value"] for r in rep.rows]), [r["scan_value"] for r in rep.rows]


@pytest.mark.parametrize("executable", ["/nonexistent/python", "false"])
def test_workers_that_cannot_start_are_said_so_and_exit_3(tmp_path, monkeypatch, capsys, executable):
    """No worker process can be started (no interpreter there; one that exits at once): one
    line saying so, exit 3, sweep.csv and sweep.json written; not a full disk (exit 4)."""
    import shutil
    from casmem.cli import main
    from casmem.pipeline import pool
    monkeypatch.setattr(pool.sys, "executable", shutil.which(executable) or executable)
    out = tmp_path / "out"
    assert main(["sweep", str(write_config(tmp_path)), "--out", str(out), "--no-plots", "--workers", "2"]) == 3
    text = capsys.readouterr()
    assert "no worker process could be started" in text.out and "--backend sequential" in text.out
    assert "free space" not in text.out + text.err and "Traceback" not in text.out + text.err
    assert (out / "sweep.csv").exists()
    assert json.loads((out / "sweep.json").read_text())["invocations"][-1]["status"] == "no workers"


def case_or_die(case):
    """sw.run_case, except that case 0.3_0.02 kills its worker every time (an OOM kill)."""
    if case.name == "0.3_0.02":
        os.kill(os.getpid(), signal.SIGKILL)
    return sw.run_case(case)


def test_a_case_that_kills_its_worker_twice_is_recorded_failed_and_the_rest_finish(tmp_path):
    cfg = cfgmod.load(write_config(tmp_path))
    out = tmp_path / "out"
    cases = sw.plan(cfg, out)
    with Folder.claim(out, "sweep", sw.sweep_names(False)):       # as run_sweep holds its folder
        got = {r["case"]: r for r in sw._parallel(cases, 2, "loky", case_or_die, sw.lost_record, sw._retried)}
    assert set(got) == {c.name for c in cases}
    bad = got.pop("0.3_0.02")
    assert bad["classification"] == "failed" and "SIGKILL" in bad["error"]
    assert len(bad["worker_deaths"]) == 2 and all("SIGKILL" in w for w in bad["worker_deaths"])
    assert all(r["classification"] != "failed" and not r["worker_deaths"] for r in got.values())
    on_disk = json.loads((out / "cases" / "0.3_0.02" / "case.json").read_text())
    assert on_disk["complete"] and on_disk["classification"] == "failed"
    # a restart keeps the record (the case would kill its worker again); --retry-failed runs it
    again = sw.run_sweep(cfg, out, backend="sequential", plots=False, log=lambda s: None)
    assert (again.computed, again.skipped) == (0, 4) and again.status == "finished"
    retry = sw.run_sweep(cfg, out, backend="sequential", plots=False, retry_failed=True, log=lambda s: None)
    assert retry.computed == 1 and {r["classification"] for r in retry.records} == {"open", "closed"}


def test_a_check_of_a_config_solves_on_the_mesh_solver_accuracy_fits(tmp_path):
    """A 1 pN/nm, 1,600 nm patch, where the table's mesh for solver.accuracy 1e-6 misses it
    (tests/test_accuracy.py): the solution casmem check checks meets the target against a
    320 x 6 reference, as casmem.scan's does."""
    flat = {"membrane.tension": 1.0, "membrane.patch_radius": 1600.0}
    raw = {"name": "acc", "scan": {"parameter": "coat.area", "start": 5000, "stop": 10000, "steps": 6}}
    ref = casmem.scan(raw, set=dict(flat, **{"mesh.intervals": 320, "mesh.degree": 6})).equilibria[-1]
    cfg = tmp_path / "acc.yaml"
    cfg.write_text(yaml.safe_dump(dict(raw, solver={"accuracy": 1e-6}, membrane={"tension": 1.0, "patch_radius": 1600.0})))
    rep = casmem.check(cfg, steps=[5], out=tmp_path / "check.csv")
    (row,) = rep.rows
    assert row["scan_value"] == pytest.approx(10000.0)
    assert abs(row["H0_nlp_per_nm"] / ref.tip_curvature_per_nm - 1) < 1e-6


def test_an_external_check_at_a_value_of_a_traced_config_is_refused(tmp_path, capsys):
    """A traced curve can hold several equilibria at one value: --at is refused (exit 2),
    pointing to a run directory's step or the continuation, before any solve."""
    from casmem.cli import main
    cfg = tmp_path / "trace.yaml"
    cfg.write_text(yaml.safe_dump(TRACE))
    ext = tmp_path / "theirs.csv"
    r = np.linspace(0.0, 400.0, 200)
    ext.write_text("r_nm,z_nm\n" + "".join(f"{a:.6f},{-0.0001 * (400 - a) ** 2:.6f}\n" for a in r))
    assert main(["check", str(cfg), "--external", str(ext), "--at", "18000"]) == 2
    err = capsys.readouterr().err
    assert "scan.method" in err and "--steps" in err and "Traceback" not in err


def slow_job(args):
    """kind "die_late": kills its worker after 1 s (every attempt); "once": on the first attempt
    at once, then returns."""
    kind, d = args
    n = len(list(Path(d).glob(f"{kind}.*")))
    Path(d, f"{kind}.{n}").write_text(str(os.getpid()))
    if kind == "die_late":
        time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGKILL)
    if n == 0:
        os.kill(os.getpid(), signal.SIGKILL)
    return kind


def test_a_retried_job_goes_to_an_idle_worker(tmp_path):
    """The retry of a job whose worker died while another worker sits idle (its own retry done):
    the idle worker takes it (the pool used to wait for a message the idle worker never sends,
    a hang seen in CI)."""
    import threading
    got, lines = [], []

    def run():
        with WorkerPool(2, lines.append) as pool:
            got.extend(pool.imap_unordered(slow_job, [("die_late", str(tmp_path)), ("once", str(tmp_path))],
                                           lost=lambda j, why: ("lost", j[0])))
    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(60.0)
    assert not t.is_alive(), "the pool hung with a retried job pending and an idle worker"
    assert sorted(map(str, got)) == sorted(map(str, ["once", ("lost", "die_late")]))
