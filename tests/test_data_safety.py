"""Nothing lost: casmem never touches a file it did not write, one writer at a time.

CASES is a table: each case prepares a tmp folder, makes one command line (casmem.cli.main, in
this process) or API call, and must end in the expected exit code or exception with a message
fragment naming the path or key to fix; every file that existed before is byte-identical
afterwards (`keep`), and a refused command leaves nothing new behind. One parametrized test runs
them all: a new case is one more Case record. Then two processes racing for one folder.

The truth is the file system itself: the bytes before and after, and the run ids inside the
step records.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pytest
import yaml

import casmem
from casmem.cli import main
from casmem.io.folder import LOCK, MANIFEST, Folder, dir_name, record_run_id

ROOT = Path(__file__).resolve().parents[1]
TINY = {"name": "tiny scan", "coat": {"area": 500},
        "scan": {"parameter": "coat.area", "start": 500, "stop": 3000, "steps": 3}, "mesh": {"intervals": 24}}
SWEEP = dict(TINY, name="tiny sweep", sweep={"tension": {"start": 0.02, "stop": 0.2, "steps": 2},
                                               "spontaneous_curvature": {"start": 0.02, "stop": 0.02, "steps": 1},
                                               "workers": 1, "backend": "sequential"})
QUIET = ["--quiet", "--no-plots"]


def write_cfg(path: Path, cfg) -> Path:
    path.write_text(yaml.safe_dump(cfg, allow_unicode=True))
    return path


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A finished tiny run (3 steps, no plots) and its config, to copy from."""
    d = tmp_path_factory.mktemp("base")
    cfg = write_cfg(d / "tiny.yaml", TINY)
    assert main(["run", str(cfg), "--out", str(d / "run"), *QUIET]) == 0
    other = write_cfg(d / "other.yaml", dict(TINY, name="other", coat={"area": 600}))
    assert main(["run", str(other), "--out", str(d / "other"), *QUIET]) == 0
    with np.load(d / "run" / "profiles.npz") as p:     # casmem's last meridian as an external CSV
        r, z = p["r_nm"][-1], p["z_nm"][-1]
    (d / "meridian.csv").write_text("r_nm,z_nm\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(r, z)))
    return d


HOLDER = """
import sys, time
from casmem.io.folder import Folder
held = [Folder.claim(p, k) for p, k in zip(sys.argv[1::2], sys.argv[2::2])]
print("held", flush=True)
sys.stdin.read()           # until the test closes the pipe
"""


@pytest.fixture(scope="module")
def held(base, tmp_path_factory):
    """A run folder and a sweep folder held by another process (their locks)."""
    d = tmp_path_factory.mktemp("held")
    shutil.copytree(base / "run", d / "run")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(d / "run"), "run", str(d / "sweep"), "sweep"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True)
    assert p.stdout.readline().strip() == "held"
    yield d, p.pid
    p.stdin.close()
    p.wait(timeout=30)


# ----------------------------------------------------------------------------- the table
@dataclass
class Ctx:
    tmp: Path
    base: Path
    held: Optional[tuple] = None
    vars: dict = field(default_factory=dict)

    def copy_run(self, name="run", src="run") -> Path:
        shutil.copytree(self.base / src, self.tmp / name)
        return self.tmp / name


@dataclass(frozen=True)
class Case:
    name: str
    setup: Callable[[Ctx], None]     # makes the folder's files; sets ctx.vars (OUT, CFG, ...)
    call: object                     # argv (str with {VAR}s) for casmem.cli.main, or fn(ctx)
    expect: object                   # an exit code, an exception type, or None (an API call returns)
    says: str = ""                   # a fragment of the message ({VAR}s filled in)
    keep: tuple = ("**",)            # the pre-existing files that must be byte-identical (globs)
    new: bool = False                # files may appear (the command writes); else nothing new
    then: Optional[Callable[[Ctx], None]] = None     # more checks afterwards
    needs_held: bool = False


def cfg(ctx, cfg_dict=TINY, name="tiny.yaml") -> Path:
    ctx.vars["CFG"] = write_cfg(ctx.tmp / name, cfg_dict)
    return ctx.vars["CFG"]


def a_users_folder(ctx):
    """The issue's example: a project folder with the user's own summary.csv, check.csv, a
    hidden .tmp, a step file and a notes file (in checkpoints/ too)."""
    cfg(ctx)
    out = ctx.vars["OUT"] = ctx.tmp / "proj"
    (out / "checkpoints").mkdir(parents=True)
    (out / "summary.csv").write_text("mine\n")
    (out / "check.csv").write_text("qc\n")
    (out / ".x.tmp").write_text("t")
    (out / ".summary.csv.abc123.tmp").write_text("looks like casmem's temp file, but is not")
    (out / "notes.txt").write_text("notes")
    (out / "checkpoints" / "step_00000.npz").write_text("s")


def passengers(ctx):
    """A folder of the user's files that casmem writes nothing of the same name into."""
    cfg(ctx)
    out = ctx.vars["OUT"] = ctx.tmp / "proj"
    out.mkdir()
    (out / "notes.txt").write_text("notes")
    (out / "check.csv").write_text("qc\n")
    (out / ".hidden.tmp").write_text("t")


def a_users_figure(ctx):
    cfg(ctx)
    (ctx.tmp / "proj").mkdir()
    (ctx.tmp / "proj" / "shapes.png").write_bytes(b"my figure")
    ctx.vars["OUT"] = ctx.tmp / "proj"


def a_users_temp(ctx):
    """A user's file whose name looks like the temp file of casmem's summary.csv."""
    cfg(ctx)
    (ctx.tmp / "proj").mkdir()
    (ctx.tmp / "proj" / ".summary.csv.abc123.tmp").write_text("mine")
    ctx.vars["OUT"] = ctx.tmp / "proj"


def rerun_keeps_passengers(ctx):
    out = ctx.vars["OUT"]
    assert main(["run", str(ctx.vars["CFG"]), "--out", str(out), *QUIET]) == 0   # casmem's now: no --force
    assert (out / "notes.txt").read_text() == "notes" and (out / "check.csv").read_text() == "qc\n"
    assert (out / ".hidden.tmp").read_text() == "t"
    manifest = json.loads((out / MANIFEST).read_text())
    assert "notes.txt" not in manifest["files"] and "summary.csv" in manifest["files"]


def run_with_user_files(ctx):
    """A casmem run folder to which the user added hidden temp-like files and a notes file."""
    cfg(ctx)
    out = ctx.vars["OUT"] = ctx.copy_run()
    (out / ".notes.tmp").write_text("mine")
    (out / "checkpoints" / ".mine.tmp").write_text("mine")
    (out / "checkpoints" / "notes.txt").write_text("mine")
    (out / "notes.txt").write_text("mine")


def run_with_a_foreign_step(ctx):
    cfg(ctx)
    out = ctx.vars["OUT"] = ctx.copy_run()
    (out / "checkpoints" / "step_00099.npz").write_bytes(b"not casmem's")


def legacy_run(ctx):
    """A run folder of casmem before manifests, whose run.json lists a user's file among its plots."""
    cfg(ctx)
    out = ctx.vars["OUT"] = ctx.copy_run()
    (out / MANIFEST).unlink()
    (out / LOCK).unlink()
    meta = json.loads((out / "run.json").read_text())
    meta["plots"] = ["notes.txt", "../outside.txt"]
    (out / "run.json").write_text(json.dumps(meta))
    (out / "notes.txt").write_text("mine")
    (ctx.tmp / "outside.txt").write_text("mine")


def legacy_then(ctx):
    out = ctx.vars["OUT"]
    assert json.loads((out / MANIFEST).read_text())["kind"] == "run"
    assert len(list((out / "checkpoints").glob("step_*.npz"))) == 3


def mixed_run(ctx):
    """A run folder whose step 1 is a record of another run (what two runs at once left)."""
    out = ctx.vars["OUT"] = ctx.copy_run()
    shutil.copy(ctx.base / "other" / "checkpoints" / "step_00001.npz", out / "checkpoints" / "step_00001.npz")
    ctx.vars["OTHER"] = json.loads((ctx.base / "other" / "run.json").read_text())["run_id"]


def external(ctx):
    cfg(ctx)
    ctx.vars["EXT"] = ctx.tmp / "theirs.csv"
    shutil.copy(ctx.base / "meridian.csv", ctx.vars["EXT"])


def report_beside_users_json(ctx):
    ctx.vars["OUT"] = ctx.copy_run()
    (ctx.tmp / "qc.json").write_text('{"mine": 1}')


def config_named_csv(ctx):
    ctx.vars["CFG"] = write_cfg(ctx.tmp / "c.csv", TINY)


def finished_run_missing(*names):
    def setup(ctx):
        cfg(ctx)
        out = ctx.vars["OUT"] = ctx.copy_run()
        for n in names:
            (out / n).unlink()
    return setup


def rebuilt_as_before(ctx):
    out, ref = ctx.vars["OUT"], ctx.base / "run"
    assert (out / "summary.csv").read_bytes() == (ref / "summary.csv").read_bytes()
    with np.load(out / "profiles.npz") as a, np.load(ref / "profiles.npz") as b:
        assert sorted(a.files) == sorted(b.files) and all(np.array_equal(a[k], b[k]) for k in b.files)
    ja, jb = (json.loads((d / "run.json").read_text()) for d in (out, ref))
    assert ja["status"] == "finished" and ja["run_id"] == jb["run_id"] and ja["config"] == jb["config"]
    strip = lambda steps: [{k: v for k, v in s.items() if k != "seconds"} for s in steps]
    assert strip(ja["steps"]) == strip(jb["steps"])


def default_folder_of(name):
    def setup(ctx):
        ctx.vars["CFG"] = write_cfg(ctx.tmp / "c.yaml", dict(TINY, name=name))
    return setup


def names_without_letters(ctx):
    """Names whose ASCII slug is empty, or the same: each gets a folder of its own, and a
    run of one leaves the others' results byte for byte."""
    names = ["膜", "Мембрана", "", "!!!", "αβ test", "γδ test"]
    dirs = []
    for i, n in enumerate(names):
        p = write_cfg(ctx.tmp / f"c{i}.yaml", dict(TINY, name=n))
        before = {q: q.read_bytes() for d in dirs for q in d.rglob("*") if q.is_file()}
        assert main(["run", str(p), *QUIET]) == 0, n
        dirs.append(Path("results") / dir_name(n))
        assert (dirs[-1] / "summary.csv").exists(), n
        assert {q: q.read_bytes() for q in before} == before, n
    assert len(set(dirs)) == len(names), dirs
    return 0


def a_run_at_the_default(ctx):
    """A finished run where results/<name> is (what scan(out=False) overwrote)."""
    shutil.copytree(ctx.base / "run", ctx.tmp / "results" / dir_name(TINY["name"]))


def in_memory(out):
    def call(ctx):
        run = casmem.scan(TINY, out=out)
        assert run.out is None and run.status == "finished" and len(run.rows) == 3
    return call


def held_run(ctx):
    ctx.vars["OUT"], ctx.vars["PID"] = ctx.held[0] / "run", ctx.held[1]
    cfg(ctx)


def held_sweep(ctx):
    ctx.vars["OUT"], ctx.vars["PID"] = ctx.held[0] / "sweep", ctx.held[1]
    cfg(ctx, SWEEP)


def foreign_case_folder(ctx):
    """A casmem sweep folder in which one case folder holds a user's file."""
    cfg(ctx, SWEEP)
    out = ctx.vars["OUT"] = ctx.tmp / "sw"
    with Folder.claim(out, "sweep", {"cases": "sweep"}):
        (out / "cases" / "0.2_0.02").mkdir(parents=True)
    (out / "cases" / "0.2_0.02" / "mine.txt").write_text("mine")


def case_left_alone(ctx):
    case = ctx.vars["OUT"] / "cases" / "0.2_0.02"
    assert sorted(p.name for p in case.iterdir()) == ["mine.txt"]       # no case.json, no lock
    assert (ctx.vars["OUT"] / "cases" / "0.02_0.02" / "case.json").exists()
    rows = (ctx.vars["OUT"] / "sweep.csv").read_text()
    assert "could not be claimed" in rows


def a_sweep_folder(ctx):
    cfg(ctx)
    out = ctx.vars["OUT"] = ctx.tmp / "sw"
    with Folder.claim(out, "sweep", {"sweep.csv": "sweep"}):
        (out / "sweep.csv").write_text("kept\n")


LONG = "a" * 300
CASES = [
    # --- item 1: a folder that is not casmem's
    Case("run into a user's folder", a_users_folder, "run {CFG} --out {OUT}", 2, "{OUT}: the folder is not empty"),
    Case("run --force never overwrites a user's file", a_users_folder, "run {CFG} --out {OUT} --force", 2,
         "summary.csv"),
    Case("run --force writes beside the user's files", passengers, "run {CFG} --out {OUT} --force --no-plots", 0,
         keep=("proj/notes.txt", "proj/check.csv", "proj/.hidden.tmp"), new=True, then=rerun_keeps_passengers),
    Case("run --force never overwrites a user's figure", a_users_figure, "run {CFG} --out {OUT} --force", 2,
         "shapes.png already exists"),
    Case("run --force --no-plots leaves a user's figure", a_users_figure, "run {CFG} --out {OUT} --force --no-plots",
         0, keep=("proj/shapes.png",), new=True),
    Case("run --force never removes a user's temp-like file", a_users_temp, "run {CFG} --out {OUT} --force", 2,
         ".summary.csv.abc123.tmp"),
    Case("run --resume into a user's folder", a_users_folder, "run {CFG} --out {OUT} --resume", 2,
         "{OUT}: the folder is not empty"),
    Case("sweep into a user's folder", a_users_folder, "sweep {CFG} --out {OUT}", 2, "--force"),
    Case("a fresh run keeps the user's files in casmem's folder", run_with_user_files,
         "run {CFG} --out {OUT} --no-plots", 0,
         keep=("run/notes.txt", "run/.notes.tmp", "run/checkpoints/.mine.tmp", "run/checkpoints/notes.txt"),
         new=True),
    Case("a step file of no run of the folder", run_with_a_foreign_step, "run {CFG} --out {OUT}", 2,
         "step_00099.npz"),
    Case("an old run folder lists a user's file among its plots", legacy_run, "run {CFG} --out {OUT} --no-plots", 0,
         keep=("run/notes.txt", "outside.txt"), new=True, then=legacy_then),
    Case("a run into a sweep's folder", a_sweep_folder, "run {CFG} --out {OUT}", 2, "casmem sweep, not of a run"),
    Case("a case folder of a user's file in a sweep", foreign_case_folder, "sweep {CFG} --out {OUT} --no-plots", 0,
         keep=("sw/cases/0.2_0.02/mine.txt",), new=True, then=case_left_alone),
    # --- item 2: default folders
    Case("names without ASCII letters get folders of their own", lambda ctx: None, names_without_letters, None,
         new=True),
    Case("a default folder holding another name's results", default_folder_of("Tiny Scan"),
         lambda ctx: (main(["run", str(ctx.vars["CFG"]), *QUIET]),
                      main(["run", str(write_cfg(ctx.tmp / "d.yaml", dict(TINY, name="tiny  scan"))), *QUIET]))[1],
         2, "'Tiny Scan'", new=True),
    # --- item 3: check --out
    Case("check --out is the --external input", external, "check {CFG} --external {EXT} --at 3000 --out {EXT}", 2,
         "{EXT}"),
    Case("check --out X.csv beside a user's X.json", report_beside_users_json, "check {OUT} --out qc.csv", 2,
         "qc.json"),
    Case("check --out a file of the checked run", lambda ctx: ctx.vars.update(OUT=ctx.copy_run()),
         "check {OUT} --out {OUT}/summary.csv", 2, "summary.csv is a file of the run"),
    Case("check --out the config itself", config_named_csv, "check {CFG} --out {CFG}", 2, "that is the input"),
    # --- item 4: foreign steps, and busy folders
    Case("check of a run whose steps are of two runs", mixed_run, "check {OUT} --quiet", 2, "{OTHER}"),
    Case("run into a folder another process writes", held_run, "run {CFG} --out {OUT}", 2, "busy: casmem process {PID}",
         needs_held=True),
    Case("resume in a folder another process writes", held_run, "run {CFG} --out {OUT} --resume", 2,
         "busy: casmem process {PID}", needs_held=True),
    Case("check writing into a folder another process writes", held_run, "check {OUT} --quiet", 2,
         "busy: casmem process {PID}", needs_held=True),
    Case("sweep into a folder another process writes", held_sweep, "sweep {CFG} --out {OUT}", 2,
         "busy: casmem process {PID}", needs_held=True),
    # --- item 5: out in the API
    Case("scan(out=False) works in memory", a_run_at_the_default, in_memory(False), None),
    Case("scan(out=None) works in memory", a_run_at_the_default, in_memory(None), None),
    Case("scan(out='') is refused", lambda ctx: None, (lambda ctx: casmem.scan(TINY, out="")),
         casmem.ConfigError, "out ''"),
    Case("scan(out=0) is refused", lambda ctx: None, (lambda ctx: casmem.scan(TINY, out=0)),
         casmem.ConfigError, "out=0"),
    Case("scan(out=5) is refused", lambda ctx: None, (lambda ctx: casmem.scan(TINY, out=5)),
         casmem.ConfigError, "out=5"),
    Case("sweep(out='') is refused", lambda ctx: None, (lambda ctx: casmem.sweep(SWEEP, out="")),
         casmem.ConfigError, "out ''"),
    Case("check(out='') is refused", lambda ctx: ctx.vars.update(OUT=ctx.copy_run()),
         (lambda ctx: casmem.check(ctx.vars["OUT"], out="")), casmem.ConfigError, "''"),
    # --- item 6: a finished run's views deleted
    Case("resume rebuilds a deleted summary.csv", finished_run_missing("summary.csv"),
         "run {CFG} --out {OUT} --resume --no-plots", 0, keep=("run/checkpoints/*",), new=True,
         then=rebuilt_as_before),
    Case("resume rebuilds deleted run.json and profiles.npz", finished_run_missing("run.json", "profiles.npz"),
         "run {CFG} --out {OUT} --resume --no-plots", 0, keep=("run/checkpoints/*", "run/summary.csv"), new=True,
         then=rebuilt_as_before),
    # --- items 12, 15: the command line
    Case("--out of a 300-character name", cfg, "run {CFG} --out " + LONG, 2, "name is too long"),
    Case("run --out ''", cfg, ["run", "{CFG}", "--out", ""], 2, "--out '': an empty path"),
    Case("sweep --out ''", lambda ctx: cfg(ctx, SWEEP), ["sweep", "{CFG}", "--out", ""], 2, "--out '': an empty path"),
    Case("run ''", lambda ctx: None, ["run", ""], 2, "the config path is empty"),
    Case("run -", lambda ctx: None, ["run", "-"], 2, "config '-'"),
]


def snapshot(d: Path) -> dict:
    return {p.relative_to(d).as_posix(): (p.read_bytes() if p.is_file() else None) for p in d.rglob("*")}


def _fill(text: str, ctx: Ctx) -> str:
    return text.format(**{k: str(v) for k, v in ctx.vars.items()})


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_data_safety(case, base, tmp_path, capsys, monkeypatch, request):
    monkeypatch.chdir(tmp_path)             # default folders (results/<name>) land here
    ctx = Ctx(tmp_path, base, request.getfixturevalue("held") if case.needs_held else None)
    case.setup(ctx)
    before = snapshot(tmp_path)
    held_before = snapshot(ctx.held[0]) if ctx.held else {}
    msg = ""
    if callable(case.call):
        if isinstance(case.expect, type):
            with pytest.raises(case.expect) as exc:
                case.call(ctx)
            msg = str(exc.value)
        else:
            got = case.call(ctx)
            out, err = capsys.readouterr()
            msg = out + err
            if case.expect is not None:
                assert got == case.expect, msg
    else:
        argv = case.call.split() if isinstance(case.call, str) else case.call
        code = main([_fill(a, ctx) for a in argv])
        out, err = capsys.readouterr()
        msg = out + err
        assert "Traceback" not in msg
        assert code == case.expect, msg
    if case.says:
        assert _fill(case.says, ctx) in msg, msg
    after = snapshot(tmp_path)
    kept = [k for k in before if before[k] is not None and any(Path(k).match(g) or g == "**" for g in case.keep)]
    changed = [k for k in kept if after.get(k) != before[k]]
    assert not changed, f"changed or gone: {changed}"
    if not case.new:
        assert sorted(set(after) - set(before)) == [], "new files"
    if ctx.held:
        assert snapshot(ctx.held[0]) == held_before
    if case.then is not None:
        case.then(ctx)


# ----------------------------------------------------------------------------- two at once
RACER = """
import sys, time
from pathlib import Path
from casmem.cli import main
go = Path(sys.argv[1])
print("ready", flush=True)
while not go.exists():          # both processes have imported casmem: now both start at once
    time.sleep(0.002)
sys.exit(main(sys.argv[2:]))
"""
RACE = {"name": "race", "coat": {"area": 500},
        "scan": {"parameter": "coat.area", "start": 500, "stop": 12000, "steps": 24}, "mesh": {"intervals": 40}}


def race(go: Path, argv: list):
    """Two racers of one command line, released together: (the processes, (out, err, code) of each)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    procs = [subprocess.Popen([sys.executable, "-c", RACER, str(go), *argv], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(2)]
    assert [p.stdout.readline().strip() for p in procs] == ["ready", "ready"]
    go.write_text("go")
    return procs, [p.communicate(timeout=120) + (p.returncode,) for p in procs]


@pytest.mark.parametrize("cmd", ["run", "sweep"])
def test_two_processes_racing_for_one_folder(tmp_path, cmd):
    """Two `casmem run` (or sweep) into one --out, released at the same moment: exactly one runs;
    the other is refused at once (exit 2) naming the one that holds the folder; every step record
    of the survivor carries its run id."""
    c = write_cfg(tmp_path / "race.yaml", RACE if cmd == "run" else dict(
        RACE, sweep={"tension": {"start": 0.02, "stop": 0.02, "steps": 1},
                     "spontaneous_curvature": {"start": 0.02, "stop": 0.02, "steps": 1},
                     "workers": 1, "backend": "sequential"}))
    for attempt in range(3):    # both exit 0 only if one started after the other ended: race again
        out, go = tmp_path / f"out{attempt}", tmp_path / f"go{attempt}"
        procs, res = race(go, [cmd, str(c), "--out", str(out)] + (["--quiet"] if cmd == "run" else [])
                          + ["--no-plots"])
        codes = sorted(r[2] for r in res)
        if codes != [0, 0]:
            break
    assert codes == [0, 2], res
    (_, err, _), = [r for r in res if r[2] == 2]
    winner = next(p for p, r in zip(procs, res) if r[2] == 0)
    assert f"busy: casmem process {winner.pid}" in err and "Traceback" not in err, err
    runs = [out] if cmd == "run" else sorted((out / "cases").iterdir())
    for d in runs:
        rid = json.loads((d / "run.json").read_text())["run_id"]
        steps = sorted((d / "checkpoints").glob("step_*.npz"))
        assert steps and {record_run_id(p) for p in steps} == {rid}
        assert len(steps) == len((d / "summary.csv").read_text().splitlines()) - 1
    assert (out / LOCK).read_bytes() == b""                  # released


def test_every_figure_name_is_claimed():
    """The figures a run or a sweep draws are the names claimed before they are written
    (casmem.io.folder RUN_PLOTS, SWEEP_PLOTS): a figure added without its name would be written
    over a user's file of that name unchecked."""
    import re
    from casmem.io.folder import RUN_PLOTS, SWEEP_PLOTS, VESICLE_SWEEP_PLOTS
    for src, names in (("casmem/io/plots.py", RUN_PLOTS), ("casmem/io/sweep_plots.py", SWEEP_PLOTS + VESICLE_SWEEP_PLOTS)):
        text = (ROOT / src).read_text()
        written = set(re.findall(r"""["']([\w.-]+\.png)["']""", text.split('"""', 2)[-1]))
        assert written and written <= set(names), (src, written - set(names))


def test_a_killed_writer_leaves_no_lock(tmp_path):
    """kill -9 of the process that holds a folder: the kernel drops its lock, and the next
    writer gets the folder at once (no stale lock to clear by hand)."""
    import signal
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_path / "d"), "run"], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, env=env, text=True)
    assert p.stdout.readline().strip() == "held"
    with pytest.raises(casmem.ConfigError, match=f"busy: casmem process {p.pid}"):
        Folder.claim(tmp_path / "d", "run")
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    with Folder.claim(tmp_path / "d", "run") as f:
        assert f.held and json.loads((tmp_path / "d" / LOCK).read_text())["pid"] == os.getpid()


# ---------------------------------------------------------------- a sweep's processes die
from sweep_procs import alive, children, rows, running_cases, start_sweep, wait_for, workers_of, write_config, TIMEOUT  # noqa: E402
import signal  # noqa: E402
from casmem.model import config as cfgmod  # noqa: E402
from casmem.pipeline import sweep as sw  # noqa: E402


def test_a_killed_worker_fails_only_its_case_which_is_retried(tmp_path):
    cfg_path = write_config(tmp_path)
    out = tmp_path / "out"
    proc = start_sweep(cfg_path, out, "--workers", "2")
    # both workers hold a case: two cases have step records and no case.json yet
    wait_for(lambda: len(running_cases(out)) >= 2, proc, "two cases running")
    victim = sorted(workers_of(proc.pid))[0]
    os.kill(victim, signal.SIGKILL)
    text, _ = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 0, text
    assert "retrying it once in a new worker" in text

    got = rows(out)
    cases = {c.name: c for c in sw.plan(cfgmod.load(cfg_path), tmp_path / "ref")}
    assert set(got) == set(cases)                       # every case in sweep.csv, none lost
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["finished_cases"] == 4 and meta["invocations"][-1]["status"] == "finished"
    recs = {p.parent.name: json.loads(p.read_text()) for p in (out / "cases").glob("*/case.json")}
    retried = [n for n, r in recs.items() if r["worker_deaths"]]
    assert len(retried) == 1, {n: r["worker_deaths"] for n, r in recs.items()}
    (name,) = retried
    assert "SIGKILL" in recs[name]["worker_deaths"][0]
    assert "retried in a new worker" in got[name]["warnings"]
    # the retried case continued from its step records to the result of the same case run
    # here, uninterrupted and in this process
    want = sw.run_case(cases[name])
    assert got[name]["classification"] == want["classification"] != "failed"
    assert int(got[name]["steps"]) == want["steps"]
    assert float(got[name]["final_coat_area_nm2"]) == pytest.approx(want["final"]["coat_area_nm2"], rel=1e-9)
    assert float(got[name]["final_tip_curvature_per_nm"]) == pytest.approx(
        want["final"]["tip_curvature_per_nm"], rel=1e-7)
    assert all(r["classification"] != "failed" for r in got.values())


def test_a_killed_sweep_leaves_no_worker_behind(tmp_path):
    cfg_path = write_config(tmp_path)
    out = tmp_path / "out"
    proc = start_sweep(cfg_path, out, "--workers", "40")      # 4 cases: 4 workers, not 40
    wait_for(lambda: running_cases(out), proc, "a case running")
    kids = children(proc.pid)
    assert 1 <= len(workers_of(proc.pid)) <= 4
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    deadline = time.monotonic() + 15
    while any(alive(c, cmd) for c, cmd in kids.items()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [c for c, cmd in kids.items() if alive(c, cmd)], kids
    text = proc.stdout.read()
    assert "4 to compute with 4 worker(s)" in text, text
    # nothing writes into the case folders any more
    files = lambda: {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    before = files()
    time.sleep(1.0)
    assert files() == before
