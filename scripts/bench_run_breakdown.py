"""Where the wall time of a whole `casmem run` goes, phase by phase, for one or more checkouts.

    python scripts/bench_run_breakdown.py [--tree PATH ...] [--before REF] [--repeats 3]
                                          [--config configs/coat-growth-low-tension.yaml]
                                          [--modes plots,no-plots] [--json OUT.json]

e.g. main's code beside this checkout's, in one invocation:

    python scripts/bench_run_breakdown.py --tree /path/to/main --repeats 3

Each tree (each --tree, with --before a clean export of that git ref of this repository, then
this checkout) runs the job as a fresh process (`python -c ... casmem.cli.main(["run", CONFIG,
"--out", TMP, "--quiet"])`, PYTHONPATH=TREE), the trees and the modes (with and without plots)
interleaved repeat by repeat so that all of them see the same machine load; one untimed run per
tree first fills the compiled-code cache. Inside the process every phase is timed exclusively
(a phase nested in another is taken out of the outer one's time), wall and CPU of the main
thread:

- start-up and exit: the interpreter before the first line of the child runs and after it
  returns (site, teardown);
- imports: every module import, wherever it happens (also the lazy ones inside a phase);
- first solve: the first SceneSolver.solve of the run (the mesh fit's cold IPOPT solve);
- steps' solves: every later SceneSolver.solve (the warm Newton steps, a fallback's IPOPT);
- refinement: the error control's re-solves of a step on re-placed meshes (ErrorControl.improve,
  its estimates apart);
- error estimates: Driver.estimate_error (and a refinement, when the tree has one);
- writer: RunWriter (set-up, add_step, amend_step, flush, the plots' manifest entries);
- plots: what the main process spends on the figures (starting the plot worker, waiting for
  it when the scan ends; everything in-process where it cannot fork);
- rest: the scan's bookkeeping, the scene, the CLI, first-use builds.

Beside them: the CPU of the other threads of the main process (a background writer) and of its
child processes (the plot worker and its forks). `plots add` is the median wall with plots minus
the median wall without: what the figures cost the user, overlap with the scan included. Per
step: the steps' solves, the estimates and the writer divided by the run's steps (the rows of
its summary.csv).

Report: min-max of each phase over the repeats, and the machine's load average at the
start and the end (a wall time measured under load is not a benchmark; compare trees only
within one run of this script).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARK = "BREAKDOWN "

# (module, attribute path, phase); attributes a tree lacks are skipped
PHASES = [
    ("casmem.solvers.scene_solver", "SceneSolver.solve", "solves"),     # first solve / steps' solves
    ("casmem.solvers.driver", "Driver.estimate_error", "error estimates"),
    ("casmem.solvers.driver", "Driver.estimate_of", "error estimates"),        # (the error control's)
    ("casmem.solvers.driver", "Driver.refine", "error estimates"),
    # the error control's re-solves on re-placed meshes (its estimates counted apart, above)
    ("casmem.solvers.control", "ErrorControl.improve", "refinement"),
    ("casmem.io.rundir", "RunWriter.__init__", "writer"),
    ("casmem.io.rundir", "RunWriter.add_step", "writer"),
    ("casmem.io.rundir", "RunWriter.amend_step", "writer"),
    ("casmem.io.rundir", "RunWriter.flush", "writer"),
    ("casmem.io.rundir", "RunWriter.finish", "writer"),
    ("casmem.io.rundir", "RunWriter.before_plots", "writer"),
    ("casmem.io.rundir", "RunWriter.record_plots", "writer"),
    ("casmem.io.rundir", "RunWriter.close", "writer"),
    ("casmem.io.plotpool", "PlotPool.__init__", "plots"),
    ("casmem.io.plotpool", "PlotPool.plot", "plots"),
    ("casmem.io.plotpool", "PlotPool.close", "plots"),
    ("casmem.pipeline.scene", "InProcessPlots.plot", "plots"),
]
ORDER = ["start-up and exit", "imports", "first solve", "steps' solves", "error estimates", "refinement", "writer",
         "plots", "rest"]
STEPS = "steps' solves"
PER_STEP = [STEPS, "error estimates", "refinement", "writer"]

CHILD = r'''
import time
t_enter = time.time()
import sys, json, threading, resource, importlib, importlib._bootstrap as boot
from collections import defaultdict
MAIN = threading.get_ident()
acc = defaultdict(lambda: [0.0, 0.0])
stack = [["rest", time.perf_counter(), time.thread_time()]]

def enter(phase):
    now, c = time.perf_counter(), time.thread_time()
    top = stack[-1]
    acc[top[0]][0] += now - top[1]
    acc[top[0]][1] += c - top[2]
    stack.append([phase, now, c])

def leave():
    now, c = time.perf_counter(), time.thread_time()
    top = stack.pop()
    acc[top[0]][0] += now - top[1]
    acc[top[0]][1] += c - top[2]
    stack[-1][1], stack[-1][2] = now, c

solves = [0]

def timed(f, phase):
    def wrapper(*a, **kw):
        if threading.get_ident() != MAIN:
            return f(*a, **kw)
        p = phase
        if phase == "solves":
            p = "first solve" if solves[0] == 0 else "steps' solves"
            solves[0] += 1
        enter(p)
        try:
            return f(*a, **kw)
        finally:
            leave()
    wrapper.__wrapped__ = f
    return wrapper

boot._find_and_load = timed(boot._find_and_load, "imports")     # every import statement's load
phases, config, out, plots = json.loads(sys.argv[1])
import casmem.cli as cli
for mod, attr, phase in phases:
    try:
        owner = importlib.import_module(mod)
        *path, name = attr.split(".")
        for p in path:
            owner = getattr(owner, p)
        f = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
    except (ImportError, AttributeError, KeyError):
        continue
    setattr(owner, name, timed(f, phase))
argv = ["run", config, "--out", out, "--quiet"] + ([] if plots else ["--no-plots"])
rc = cli.main(argv)
leave_all = stack[-1]
now, c = time.perf_counter(), time.thread_time()
acc[leave_all[0]][0] += now - leave_all[1]
acc[leave_all[0]][1] += c - leave_all[2]
own = resource.getrusage(resource.RUSAGE_SELF)
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
import csv, os
with open(os.path.join(out, "summary.csv")) as fh:
    n_steps = max(sum(1 for _ in csv.DictReader(fh)), 1)
print("BREAKDOWN " + json.dumps({"rc": rc, "steps": n_steps, "enter": t_enter, "leave": time.time(), "phases": acc,
      "other_threads_cpu": own.ru_utime + own.ru_stime - time.thread_time(),
      "children_cpu": kids.ru_utime + kids.ru_stime}), flush=True)
'''


def export(ref: str, dest: Path) -> Path:
    """A clean copy of `ref`'s tree of this repository (git archive)."""
    dest.mkdir(parents=True)
    arch = subprocess.run(["git", "-C", str(ROOT), "archive", ref], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch, check=True)
    return dest


def describe(tree: str) -> str:
    """'<branch> <short commit>' of a git checkout (+ ' (modified)' with uncommitted changes)."""
    def git(*a):
        return subprocess.run(["git", "-C", tree, *a], capture_output=True, text=True).stdout.strip()
    head = git("rev-parse", "--short", "HEAD")
    if not head:
        return tree
    dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    return f"{git('rev-parse', '--abbrev-ref', 'HEAD')} {head}" + (" (modified)" if dirty else "")


def run_once(tree: Path, config: str, out: Path, plots: bool) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    arg = json.dumps([PHASES, config, str(out), plots])
    t0 = time.time()
    p = subprocess.run([sys.executable, "-c", CHILD, arg], cwd=tree, env=env, capture_output=True, text=True)
    t1 = time.time()
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith(MARK)]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"{tree} ({'plots' if plots else 'no plots'}) failed ({p.returncode}): {p.stderr[-3000:]}")
    shutil.rmtree(out, ignore_errors=True)
    info = json.loads(lines[-1][len(MARK):])
    if info["rc"] != 0:
        raise RuntimeError(f"{tree}: casmem run exited {info['rc']}: {p.stderr[-2000:]}")
    wall = {k: v[0] for k, v in info["phases"].items()}
    cpu = {k: v[1] for k, v in info["phases"].items()}
    wall["start-up and exit"] = (info["enter"] - t0) + (t1 - info["leave"])
    return {"wall": wall, "cpu": cpu, "total_wall": t1 - t0, "steps": info["steps"], "main_cpu": sum(cpu.values()),
            "other_threads_cpu": max(info["other_threads_cpu"], 0.0), "children_cpu": info["children_cpu"]}


def summarize(runs: list) -> dict:
    def stat(values):
        return {"min": min(values), "max": max(values), "median": statistics.median(values)}
    out = {"phases": {}, "n": len(runs)}
    names = ORDER + sorted({k for r in runs for k in r["wall"]} - set(ORDER))
    for k in names:
        out["phases"][k] = {"wall": stat([r["wall"].get(k, 0.0) for r in runs]),
                            "cpu": stat([r["cpu"].get(k, 0.0) for r in runs]) if k != "start-up and exit" else None}
    for k in ("total_wall", "main_cpu", "other_threads_cpu", "children_cpu"):
        out[k] = stat([r[k] for r in runs])
    out["plots_share"] = stat([r["wall"].get("plots", 0.0) / r["total_wall"] for r in runs])
    out["per_step_ms"] = {k: stat([1e3 * r["wall"].get(k, 0.0) / r["steps"] for r in runs]) for k in PER_STEP}
    out["steps"] = stat([r["steps"] for r in runs])
    return out


def report(res: dict) -> str:
    cols = [(t, m) for t in res["trees"] for m in res["modes"]]
    label = {(t, m): f"{res['names'][t]}, {m}" for t, m in cols}
    L = [f"`casmem run {res['config']}`: {res['repeats']} interleaved repeats; load average "
         f"{res['load_start'][0]:.2f} / {res['load_start'][1]:.2f} / {res['load_start'][2]:.2f} at the start, "
         f"{res['load_end'][0]:.2f} / {res['load_end'][1]:.2f} / {res['load_end'][2]:.2f} at the end "
         f"({os.cpu_count()} cores). Seconds, min-max; wall of the main process, CPU of its main thread "
         "in brackets.", "",
         "| phase | " + " | ".join(label[c] for c in cols) + " |", "|---|" + "---|" * len(cols)]
    s = {c: res["summary"][c[0]][c[1]] for c in cols}
    names = list(dict.fromkeys(k for c in cols for k in s[c]["phases"]))
    for k in names:
        cells = []
        for c in cols:
            p = s[c]["phases"].get(k)
            if p is None:
                cells.append("-")
                continue
            cell = f"{p['wall']['min']:.3f}-{p['wall']['max']:.3f}"
            if p["cpu"] is not None:
                cell += f" ({p['cpu']['min']:.3f}-{p['cpu']['max']:.3f})"
            cells.append(cell)
        L.append(f"| {k} | " + " | ".join(cells) + " |")
    for key, what in (("total_wall", "**whole process, wall**"), ("main_cpu", "CPU, main thread"),
                      ("other_threads_cpu", "CPU, other threads (background writer)"),
                      ("children_cpu", "CPU, child processes (plot worker and its forks)")):
        L.append(f"| {what} | " + " | ".join(f"{s[c][key]['min']:.3f}-{s[c][key]['max']:.3f}" for c in cols) + " |")
    L.append("| plots' wait / whole wall | " + " | ".join(
        f"{s[c]['plots_share']['min']:.1%}-{s[c]['plots_share']['max']:.1%}" for c in cols) + " |")
    for k in PER_STEP:
        L.append(f"| {k}, ms per step | " + " | ".join(
            f"{s[c]['per_step_ms'][k]['min']:.2f}-{s[c]['per_step_ms'][k]['max']:.2f}" for c in cols) + " |")
    L.append("| steps | " + " | ".join(f"{s[c]['steps']['min']:.0f}" for c in cols) + " |")
    if set(res["modes"]) == {"plots", "no-plots"}:
        L.append("")
        for t in res["trees"]:
            a = s[(t, "plots")]["total_wall"]["median"]
            b = s[(t, "no-plots")]["total_wall"]["median"]
            L.append(f"- {res['names'][t]}: plots add {a - b:.3f} s to the median whole-process wall "
                     f"({(a - b) / a:.1%} of {a:.3f} s)")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", help="a git ref of this repository to compare with (exported to a temp dir)")
    ap.add_argument("--tree", action="append", default=[], help="another checkout to measure (repeatable)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--config", default="configs/coat-growth-low-tension.yaml")
    ap.add_argument("--modes", default="plots,no-plots", help="comma-separated: plots, no-plots")
    ap.add_argument("--json", help="write the raw timings and the summary here")
    args = ap.parse_args(argv)
    modes = [m for m in args.modes.split(",") if m]
    with tempfile.TemporaryDirectory(prefix="casmem-breakdown-") as tmp:
        tmp = Path(tmp)
        trees, names = [], {}
        if args.before:
            t = str(export(args.before, tmp / "before"))
            trees.append(t)
            names[t] = f"before ({args.before})"
        for t in args.tree:
            t = str(Path(t).resolve())
            trees.append(t)
            names[t] = describe(t)
        if str(ROOT) not in trees:
            trees.append(str(ROOT))
            names[str(ROOT)] = describe(str(ROOT))
        config = str((ROOT / args.config).resolve()) if not Path(args.config).is_absolute() else args.config
        load_start = os.getloadavg()
        for t in trees:                                   # the compiled-code cache, the IPOPT probe
            run_once(Path(t), config, tmp / "warm", plots=False)
        raw = {t: {m: [] for m in modes} for t in trees}
        for r in range(args.repeats):
            for t in trees:
                for m in modes:
                    one = run_once(Path(t), config, tmp / "out", plots=m == "plots")
                    raw[t][m].append(one)
                    print(f"[{r + 1}/{args.repeats}] {names[t]}, {m}: {one['total_wall']:.2f} s wall, "
                          f"plots {one['wall'].get('plots', 0.0):.2f}, writer {one['wall'].get('writer', 0.0):.2f}, "
                          f"steps' solves {one['wall'].get(STEPS, 0.0):.2f}", file=sys.stderr, flush=True)
        res = {"config": args.config, "repeats": args.repeats, "modes": modes, "trees": trees, "names": names,
               "load_start": load_start, "load_end": os.getloadavg(),
               "summary": {t: {m: summarize(raw[t][m]) for m in modes} for t in trees}}
    md = report(res)
    print(md)
    if args.json:
        Path(args.json).write_text(json.dumps(dict(res, raw=raw), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
