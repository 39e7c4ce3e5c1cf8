"""Every failure is a clear message and a non-zero exit, never a traceback, and nothing
already written is lost: a table of the cases users hit, and fuzzing of the CLI arguments."""
import csv
import errno
import importlib
import json
import os
import shutil
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from casmem.cli import main

TINY = {"name": "tiny", "coat": {"area": 5000}, "mesh": {"intervals": 16}}
SCAN = {"name": "tiny scan", "coat": {"area": 500},
        "scan": {"parameter": "coat.area", "start": 500, "stop": 3000, "steps": 4}, "mesh": {"intervals": 24}}
SWEEP = dict(SCAN, sweep={"tension": {"start": 0.02, "stop": 0.02, "steps": 1},
                          "spontaneous_curvature": {"start": 0.02, "stop": 0.02, "steps": 1}})


def write(d: Path, cfg, name="c.yaml") -> Path:
    p = d / name
    p.write_text(cfg if isinstance(cfg, str) else yaml.safe_dump(cfg))
    return p


def unwritable(tmp_path: Path) -> Path:
    """A directory casmem cannot write into (root ignores permission bits: use /sys then)."""
    if os.geteuid() == 0:
        return Path("/sys/casmem-test-out")
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o555)
    return d / "out"


def call(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return code, out, err


# ------------------------------------------------------------------------ output paths
@pytest.mark.parametrize("cmd", ["run", "sweep", "check"])
@pytest.mark.parametrize("where,words", [("unwritable", "cannot write there"),
                                         ("a file", "exists and is not a directory"),
                                         ("under a file", "a part of the path is a file")])
def test_bad_output_paths_are_refused_before_any_solve(tmp_path, capsys, cmd, where, words):
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    out = {"unwritable": unwritable(tmp_path), "a file": afile, "under a file": afile / "sub"}[where]
    cfg = write(tmp_path, SWEEP if cmd == "sweep" else SCAN)
    code, out_text, err = call(capsys, cmd, cfg, "--out", out, *(["--quiet"] if cmd == "run" else []))
    assert code == 2
    assert words in err and str(out) in err
    assert "solving" not in out_text and afile.read_text() == "keep me"


def disk_fills_after(monkeypatch, n_writes):
    """Make every atomic write after the first n_writes fail with ENOSPC."""
    import casmem.io.atomic as atomic
    real, count = atomic.atomic_write, {"n": 0}

    def flaky(path, data, durable=False):
        count["n"] += 1
        if count["n"] > n_writes:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data, durable)
    mods = ("casmem.io.atomic", "casmem.io.rundir", "casmem.io.report", "casmem.io.cusps", "casmem.pipeline.sweep")
    for mod in mods:          # all imported first: a module imported later would bind `flaky` for good
        importlib.import_module(mod)
    for mod in mods:
        monkeypatch.setattr(f"{mod}.atomic_write", flaky, raising=False)
    return count


def rows_of(d: Path):
    return [{k: v for k, v in r.items() if k != "solve_seconds"} for r in csv.DictReader(open(d / "summary.csv"))]


def test_full_disk_mid_run_keeps_the_records_and_resume_finishes(tmp_path, capsys, monkeypatch):
    cfg = write(tmp_path, SCAN)
    assert call(capsys, "run", cfg, "--out", tmp_path / "ref", "--quiet", "--no-plots")[0] == 0
    with monkeypatch.context() as m:
        disk_fills_after(m, 3)            # the fresh start (summary.csv, run.json), then one step record
        code, out, err = call(capsys, "run", cfg, "--out", tmp_path / "full", "--quiet", "--no-plots")
    assert code == 4 and "the disk is full" in err and "--resume" in err
    assert "write failed after" in out and "solutions converged" not in out + err   # no all-is-well line
    assert len(list((tmp_path / "full" / "checkpoints").glob("step_*.npz"))) >= 1
    json.loads((tmp_path / "full" / "run.json").read_text())      # a whole file, not half of one
    code, _, _ = call(capsys, "run", cfg, "--out", tmp_path / "full", "--quiet", "--no-plots", "--resume")
    assert code == 0 and rows_of(tmp_path / "full") == rows_of(tmp_path / "ref")


def test_full_disk_in_a_check_report(tmp_path, capsys, monkeypatch):
    cfg = write(tmp_path, dict(SCAN, scan=dict(SCAN["scan"], steps=2, stop=1000)))
    with monkeypatch.context() as m:
        disk_fills_after(m, 0)
        code, out, err = call(capsys, "check", cfg, "--out", tmp_path / "rep")
    assert code == 4 and "the disk is full" in err and "consistent" in out


# ------------------------------------------------------------------------ configs and arguments
CASES = [
    ("load settings without a load", {"name": "x", "load": {"control": "tip_depth", "value": -50}},
     "load.control: set, but load.type is null"),
    ("a load without its value", {"name": "x", "load": {"type": "tip_pull"}}, "load.value: required"),
    ("one step and a stop", dict(SCAN, scan=dict(SCAN["scan"], steps=1)), "scan.steps: 1 solves only"),
    ("a duplicate key", "name: x\nmembrane: {tension: 0.02}\nmembrane: {tension: 0.2}\n", "given twice"),
    ("the old trace switch", dict(SCAN, scan=dict(SCAN["scan"], trace=True)), "scan.method"),
]


@pytest.mark.parametrize("what,cfg,words", CASES, ids=[c[0] for c in CASES])
def test_silent_defaults_are_errors(tmp_path, capsys, what, cfg, words):
    code, _, err = call(capsys, "run", write(tmp_path, cfg), "--out", tmp_path / "o")
    assert code == 2 and words in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("args,words", [(["--bvp-tol", "-1"], "--bvp-tol"), (["--bvp-tol", "nan"], "--bvp-tol"),
                                        (["--bvp-max-nodes", "0"], "--bvp-max-nodes"),
                                        (["--every", "0"], "--every"), (["--steps", "x"], "--steps"),
                                        (["--steps", "1", "--every", "2"], "not both"),
                                        (["--at", "3"], "--at only goes with --external")])
def test_check_arguments_are_validated(tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)             # the default report folder, results/<name>
    code, _, err = call(capsys, "check", write(tmp_path, SCAN), *args)
    assert code == 2 and words in err and "solving" not in err


def test_nothing_converged_exits_3_without_plots(tmp_path, capsys):
    cfg = write(tmp_path, dict(SCAN, solver={"max_iter": 1, "max_halvings": 0}))
    code, out, err = call(capsys, "run", cfg, "--out", tmp_path / "o", "--quiet")
    assert code == 3 and "no solution converged" in err and "failed at" in out
    assert not list((tmp_path / "o").glob("*.png"))


def test_a_fresh_run_removes_what_an_earlier_run_derived(tmp_path, capsys):
    cfg = write(tmp_path, SCAN)
    out = tmp_path / "o"
    assert call(capsys, "run", cfg, "--out", out, "--quiet")[0] == 0
    assert call(capsys, "check", out, "--steps", "0", "--quiet")[0] in (0, 1)    # coarse: may be far off
    assert (out / "check.csv").exists() and list(out.glob("*.png"))
    (out / "mine.txt").write_text("a user's own file")
    assert call(capsys, "run", cfg, "--out", out, "--quiet", "--no-plots")[0] == 0
    assert not (out / "check.csv").exists() and not (out / "check.json").exists() and not list(out.glob("*.png"))
    assert (out / "mine.txt").read_text() == "a user's own file"


def test_a_coat_inside_its_own_edge_is_noted(tmp_path, capsys):
    cfg = write(tmp_path, {"name": "x", "coat": {"area": 30, "spontaneous_curvature": 0.5},
                           "mesh": {"intervals": 16}})
    code, _, err = call(capsys, "run", cfg, "--out", tmp_path / "o", "--quiet", "--no-plots")
    assert code == 0 and "note: coat.area" in err and "62%" in err
    assert json.loads((tmp_path / "o" / "run.json").read_text())["notes"]


def test_load_target_column_is_filled(tmp_path, capsys):
    cfg = write(tmp_path, dict(TINY, load={"type": "coat_pull", "control": "displacement", "value": -10.0}))
    assert call(capsys, "run", cfg, "--out", tmp_path / "o", "--quiet", "--no-plots")[0] == 0
    row = next(csv.DictReader(open(tmp_path / "o" / "summary.csv")))
    assert float(row["load_target"]) == -10.0 and float(row["load_displacement_nm"]) == pytest.approx(-10.0)


def test_progress_bar_shows_its_whole_label_and_fills_on_a_stop():
    import io
    from casmem.solvers.driver import Progress
    label = "coat growth at low tension (0.002 pN/nm) with a long name"
    buf = io.StringIO()
    p = Progress(True, label, total=10, file=buf)
    if p.bar is None:
        pytest.skip("tqdm not installed")
    p.update()
    p.close(complete=True)          # a stop rule ended the scan after 1 of 10 steps
    text = buf.getvalue()
    assert label in text and "10/10" in text


# ------------------------------------------------------------------------ fuzzing the CLI
TOKENS = st.sampled_from([
    "--out", "--set", "--resume", "--quiet", "--no-plots", "--steps", "--every", "--edge", "--external",
    "--at", "--noise", "--bvp-tol", "--bvp-max-nodes", "--workers", "--backend", "--retry-failed",
    "0", "1", "-1", "2.5", "nan", "inf", "1e400", "", "x", "natural", "paper", "both", "dask", "loky",
    "mesh.intervals=8", "mesh.intervals=-3", "membrane.tension=abc", "coat.area=1e9", "scan.steps=2",
    "nokey=1", "=3", "coat=7", "membrane.tension", "OUTDIR", "AFILE", "AFILE/sub", "MISSING.csv", "CONFIG",
])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(["run", "sweep", "check", "config", "bogus"]),
       st.sampled_from(["CONFIG", "SWEEP", "MISSING.yaml", "AFILE", "OUTDIR"]), st.lists(TOKENS, max_size=6))
def test_fuzzed_command_lines_end_in_a_message_and_an_exit_code(tmp_path, capsys, monkeypatch, cmd, target,
                                                                tokens):
    base = tmp_path / "fz"
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir()
    monkeypatch.chdir(base)                 # a command line without --out writes results/<name> here
    sub = {"CONFIG": write(base, dict(TINY, mesh={"intervals": 8})), "SWEEP": write(base, SWEEP, "s.yaml"),
           "AFILE": base / "afile", "OUTDIR": base / "out", "MISSING.csv": base / "missing.csv",
           "MISSING.yaml": base / "missing.yaml"}
    sub["AFILE"].write_text("keep me")
    subst = lambda t: str(sub[t.split("/")[0]]) + (t[len(t.split("/")[0]):] if "/" in t else "") \
        if t.split("/")[0] in sub else t
    argv = [cmd, subst(target)] + [subst(t) for t in tokens]
    try:
        code = main(argv)
    except SystemExit as exc:          # argparse: a usage message and exit 2
        code = exc.code
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, argv
    assert code in (0, 1, 2, 3, 4), (argv, code, err)
    if code == 2:
        assert err.strip(), argv                              # a message says what was wrong
    assert sub["AFILE"].read_text() == "keep me"              # nothing already written is lost


def test_a_closed_stdout_is_no_traceback():
    """`casmem config | head -1`: the reader leaves early; no traceback, exit 0."""
    import subprocess
    import sys
    p = subprocess.Popen([sys.executable, "-m", "casmem", "config"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 0 and "Traceback" not in err
