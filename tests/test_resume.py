"""No lost results: step records, --resume, and runs killed at random moments.

The truth is an uninterrupted run of the same config in the same code: a resumed run
must reproduce it exactly (every summary.csv number except solve_seconds, every
profile array, run.json's steps, folds and events), because the warm start is read
back bit for bit. The scene (intermediate tension, coarse mesh) has everything the
loop state carries: plain steps, a fold with a jump, halved sub-steps after it, and
the neck stop rule.
"""
import csv
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import yaml

from casmem.cli import main
from casmem.result import StepFlag, flags_of
from casmem.transcription.solution import Solution
from casmem.transcription.structure import structure_of
from casmem.io.atomic import TMP_SUFFIX, remove_temp_files
from casmem.io.folder import LOCK, MANIFEST
from casmem.io.records import (read_checkpoint, solution_arrays,
                             solution_from_arrays)

ROOT = Path(__file__).resolve().parents[1]
SCENE = {
    "name": "resume test",
    "membrane": {"tension": 0.02},
    "coat": {"area": 500, "spontaneous_curvature": 0.02},
    "scan": {"parameter": "coat.area", "start": 500, "stop": 31416, "steps": 40,
             "stop_when": {"neck_radius_below": 5}},
    "mesh": {"intervals": 40},
    "solver": {"max_iter": 20,    # few enough that the steps after the fold need halving
               "accuracy": None,    # a fixed coarse mesh without a tolerance (no 'inaccurate' flags)
               # estimates at most 10 steps apart, the rows between carrying the last one grown:
               # a resume must rebuild the carry from the records alone
               "error_every": 10},
}
TIMING = ("solve_seconds",)


def write_cfg(d: Path, cfg=SCENE) -> Path:
    p = d / "scene.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def run(cfg_path, out, *extra) -> int:
    return main(["run", str(cfg_path), "--out", str(out), "--quiet", "--no-plots", *extra])


def table(d: Path):
    rows = list(csv.DictReader(open(d / "summary.csv")))
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def untimed(steps):
    return json.dumps([{k: v for k, v in s.items() if k != "seconds"} for s in steps])


def assert_same_run(got: Path, ref: Path):
    assert table(got) == table(ref)
    with np.load(got / "profiles.npz") as a, np.load(ref / "profiles.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for k in b.files:
            assert np.array_equal(a[k], b[k]), k
    ja, jb = (json.loads((d / "run.json").read_text()) for d in (got, ref))
    assert ja["status"] == jb["status"] == "finished"
    assert untimed(ja["steps"]) == untimed(jb["steps"])
    assert json.dumps(ja["folds"]) == json.dumps(jb["folds"])
    assert [e for e in ja["events"] if not e.startswith("resumed")] == jb["events"]
    assert ja["config"] == jb["config"]
    for key in ("barriers", "equal_energy_value"):       # a traced jump's bistable range
        assert json.dumps(ja.get(key)) == json.dumps(jb.get(key)), key


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    cfg = write_cfg(d)
    assert run(cfg, d / "out") == 0
    rows = table(d / "out")
    flags = [flags_of(r["flag"]) for r in rows]
    # the scene exercises what the loop state carries
    assert (StepFlag.JUMP,) in flags and flags[-1] == (StepFlag.STOP,), flags
    meta = json.loads((d / "out" / "run.json").read_text())
    assert any(s["substeps"] > 1 for s in meta["steps"])
    # the jump is a traced sub-walk inside one step (both folds, the barriers), which a
    # resume from the record before it (the "jump" case below) must retrace bit for bit
    assert [(f["kind"], f["turn"]) for f in meta["folds"]] == [("traced", "maximum"), ("traced", "minimum")]
    assert any(e.startswith("traced from") and "2 fold(s)" in e for e in meta["events"])
    assert meta["barriers"] and meta["equal_energy_value"] is not None
    return cfg, d / "out"


def copy_killed_after(ref: Path, dst: Path, n: int, damage: bool = False) -> Path:
    """The run directory as a kill right after step n-1's record would leave it:
    later checkpoints never written (or the next one damaged, later ones stale),
    summary/profiles/run.json from an earlier moment, run.json still 'running'."""
    shutil.copytree(ref, dst)
    ck = sorted((dst / "checkpoints").glob("step_*.npz"))
    for p in ck[n:]:
        if damage and p == ck[n]:
            p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])   # a half-copied file
        elif not damage:
            p.unlink()
    meta = json.loads((dst / "run.json").read_text())
    meta.update(status="running", finished=False, steps=meta["steps"][: max(n - 1, 0)])
    (dst / "run.json").write_text(json.dumps(meta))
    (dst / ".summary.csv.abc123.tmp").write_text("half a fil")      # a killed atomic write
    return dst


def test_solution_roundtrip_is_bit_identical(reference):
    _, ref = reference
    rec = read_checkpoint(ref / "checkpoints" / "step_00025.npz")
    sol = rec["solution"]
    b = io.BytesIO()
    np.savez(b, **solution_arrays(sol))
    b.seek(0)
    with np.load(b) as z:
        back = solution_from_arrays(z)
    for f in fields(Solution):
        a, c = getattr(sol, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == c.dtype and a.tobytes() == c.tobytes(), f.name
        elif f.name == "structure":
            assert a == c
        else:
            assert json.dumps(a) == json.dumps(c), f.name


def kept(ref: Path, where: str) -> int:
    flags = [r["flag"] for r in table(ref)]
    j = flags.index("jump")
    return {"start": 0, "mid": j // 2, "jump": j, "after_jump": j + 1,
            "before_stop": len(flags) - 1, "all": len(flags)}[where]


# records kept: none, mid-branch, up to the jump row (the next one damaged, later ones
# stale), up to the sub-stepped row after it, all but the stop row, all (not written out)
@pytest.mark.parametrize("where,damage", [("start", False), ("mid", False), ("jump", True),
                                          ("after_jump", False), ("before_stop", False), ("all", False)])
def test_resume_after_kill_gives_the_uninterrupted_result(reference, tmp_path, where, damage):
    cfg, ref = reference
    n = kept(ref, where)
    out = copy_killed_after(ref, tmp_path / "out", n, damage)
    assert run(cfg, out, "--resume") == 0
    assert_same_run(out, ref)
    assert not list(out.glob(".*" + TMP_SUFFIX)) and not list(out.glob("checkpoints/.*"))
    events = json.loads((out / "run.json").read_text())["events"]
    assert f"resumed after {n} finished steps" in events


def test_resume_of_a_finished_run_does_nothing(reference, tmp_path, capsys):
    cfg, ref = reference
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert run(cfg, out, "--resume") == 0
    assert "already finished" in capsys.readouterr().out
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_resume_with_another_config_names_the_keys(reference, tmp_path, capsys):
    cfg, ref = reference
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    before = (out / "summary.csv").read_bytes()
    code = run(cfg, out, "--resume", "--set", "membrane.tension=0.03", "--set", "mesh.intervals=41")
    err = capsys.readouterr().err
    assert code == 2
    assert "membrane.tension: 0.02 in the run, 0.03 now" in err and "mesh.intervals" in err
    assert "--out" in err and "drop --resume" in err and "Traceback" not in err
    assert (out / "summary.csv").read_bytes() == before


def test_fresh_run_drops_an_old_runs_checkpoints(reference, tmp_path):
    """Without --resume the old steps must go, or a later resume could mix two runs."""
    cfg, ref = reference
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    short = dict(SCENE, scan=dict(SCENE["scan"], steps=3, stop=2000))
    assert run(write_cfg(tmp_path, short), out) == 0
    assert len(list((out / "checkpoints").glob("step_*.npz"))) == 3
    assert json.loads((out / "run.json").read_text())["run_id"] != json.loads((ref / "run.json").read_text())["run_id"]


def test_resume_keeps_the_consecutive_failure_count(tmp_path):
    """Every step fails: three in a row stop the scan, counted across the interruption."""
    cfg = dict(SCENE, solver={"max_iter": 1, "max_halvings": 0},
               scan={"parameter": "coat.area", "start": 5000, "stop": 6000, "steps": 6})
    p = write_cfg(tmp_path, cfg)
    assert run(p, tmp_path / "ref") == 3              # nothing converged: exit 3
    assert [r["status"] for r in table(tmp_path / "ref")] == ["failed"] * 3
    out = copy_killed_after(tmp_path / "ref", tmp_path / "out", 2)
    assert run(p, out, "--resume") == 3
    assert table(out) == table(tmp_path / "ref")
    assert json.loads((out / "run.json").read_text())["events"][-1].startswith("stopped: 3 consecutive")


def test_sigint_in_process_stops_between_steps_and_resumes(reference, tmp_path):
    """SIGINT while the scan runs (even inside IPOPT) ends it cleanly; resume completes it."""
    from casmem.solvers.continuation import Continuation
    from casmem.io.rundir import RunWriter
    from casmem.model.config import load
    from casmem.model.scene import Scene
    cfg, ref = reference
    scene = Scene(load(cfg))
    out = tmp_path / "out"
    w = RunWriter(out, scene, structure_of(scene))
    sent = []

    def on_step(step):
        if len(sent) == 0 and step.value > 15000:
            os.kill(os.getpid(), signal.SIGINT)   # delivered at once: the next check sees it
            sent.append(step.value)

    before = signal.getsignal(signal.SIGINT)      # SIG_IGN when pytest runs in the background
    with pytest.raises(KeyboardInterrupt):
        Continuation(scene, sink=w, progress=False, on_step=on_step).run()
    assert signal.getsignal(signal.SIGINT) is before      # the handler in place before, restored
    w.close()                                     # the folder's lock: one writer at a time
    n_done = len(table(out))
    assert 0 < n_done < len(table(ref))
    with RunWriter(out, scene, structure_of(scene), resume=True) as w2:
        assert len(w2.records) == n_done
        cont = Continuation(scene, sink=w2, progress=False).run()
        w2.events.append(f"stopped: {cont.stopped_by}")
        w2.flush(final=True, status="finished")
    assert_same_run(out, ref)


def test_sigint_inside_a_traced_jump_resumes_to_the_uninterrupted_result(reference, tmp_path, monkeypatch):
    """Ctrl-C in the middle of the traced sub-walk of the jump step (between two traced
    points, past the open fold): the step is not recorded, and the resumed run traces it again
    from the record before, to the same rows, folds, events and barriers."""
    from casmem.solvers.continuation import Continuation
    from casmem.solvers.trace import Tracer
    from casmem.io.rundir import RunWriter
    from casmem.model.config import load
    from casmem.model.scene import Scene
    cfg, ref = reference
    scene = Scene(load(cfg))
    out = tmp_path / "out"
    w = RunWriter(out, scene, structure_of(scene))
    real, sent = Tracer.emit_point, []

    def emit_point(self, pt):
        real(self, pt)
        if not sent and self.start is not None and self.folds:   # in the jump's trace, past a fold
            os.kill(os.getpid(), signal.SIGINT)
            sent.append(pt.value)
    monkeypatch.setattr(Tracer, "emit_point", emit_point)
    with pytest.raises(KeyboardInterrupt):
        Continuation(scene, sink=w, progress=False).run()
    w.close()
    assert sent
    n_done = len(table(out))
    assert table(out) == table(ref)[:n_done] and table(ref)[n_done]["flag"] == "jump"
    monkeypatch.setattr(Tracer, "emit_point", real)
    with RunWriter(out, scene, structure_of(scene), resume=True) as w2:
        cont = Continuation(scene, sink=w2, progress=False).run()
        w2.events.append(f"stopped: {cont.stopped_by}")
        w2.flush(final=True, status="finished")
    assert_same_run(out, ref)


def _files_parse(out: Path):
    """Every file a killed run leaves is whole; the only others are atomic_write temps and the
    folder's manifest and lock."""
    for p in out.rglob("*"):
        if p.is_dir():
            continue
        if p.name == MANIFEST:
            assert json.loads(p.read_text())["run_ids"], p
            continue
        if p.name.startswith("."):
            assert p.name.endswith(TMP_SUFFIX) or p.name == LOCK, p
            continue
        if p.suffix == ".csv":
            rows = list(csv.DictReader(open(p)))
            assert all(r["step"] == str(i) for i, r in enumerate(rows))
        elif p.suffix == ".json":
            json.loads(p.read_text())
        elif p.suffix == ".npz":
            with np.load(p) as z:
                for k in z.files:
                    z[k]
            if p.parent.name == "checkpoints":
                assert read_checkpoint(p) is not None, p
        else:
            raise AssertionError(f"unexpected file {p}")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_kill_at_a_random_moment_then_resume(reference, tmp_path, sig):
    cfg, ref = reference
    out = tmp_path / "out"
    seed = int.from_bytes(os.urandom(4), "little")
    delay = random.Random(seed).uniform(0.0, 0.3)
    cmd = [sys.executable, "-m", "casmem", "run", str(cfg), "--out", str(out), "--quiet", "--no-plots"]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t_end = time.time() + 60
    while time.time() < t_end and proc.poll() is None:       # a few steps first
        try:
            if len((out / "summary.csv").read_text().splitlines()) > 4:
                break
        except OSError:
            pass
        time.sleep(0.01)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    note = f"seed {seed}, delay {delay:.3f} s, rc {proc.returncode}, stderr {err.decode()[-500:]}"
    if proc.returncode != 0:   # it may have finished before the signal arrived
        assert proc.returncode == (-signal.SIGKILL if sig == signal.SIGKILL else 130), note
    _files_parse(out)
    partial = table(out)
    assert partial == table(ref)[: len(partial)], note   # what was written is the reference's
    n_ck = len(list((out / "checkpoints").glob("step_*.npz")))
    assert len(partial) <= n_ck, note                     # the record is written first
    if sig == signal.SIGINT and proc.returncode == 130:
        assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
        assert len(partial) == n_ck                       # a clean stop: views are complete
    res = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True, timeout=120)
    assert res.returncode == 0, note + res.stderr.decode()[-1000:]
    assert_same_run(out, ref)
    assert not [p for p in out.rglob(".*") if p.is_file() and p.name not in (MANIFEST, LOCK)], note
    assert (out / LOCK).read_bytes() == b""                # released: no holder named


WRITER = """
import sys
from pathlib import Path
from casmem.io.atomic import atomic_write
p, i = Path(sys.argv[1]), 0
while True:
    atomic_write(p, bytes([65 + i % 2]) * 3_000_000)
    i += 1
"""


def test_atomic_write_survives_sigkill(tmp_path):
    """Killed while rewriting a 3 MB file over and over: the file is always one whole
    version, and what is left besides is a hidden temp file that the run cleans up."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    rng = random.Random(int.from_bytes(os.urandom(4), "little"))
    target = tmp_path / "blob.bin"
    leftovers = 0
    for _ in range(4):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], cwd=ROOT, env=env)
        t_end = time.time() + 60
        while not target.exists() and time.time() < t_end:
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.2))
        proc.kill()
        proc.wait()
        data = target.read_bytes()
        assert len(data) == 3_000_000 and data in (b"A" * len(data), b"B" * len(data))
        others = [p for p in tmp_path.iterdir() if p != target]
        assert all(p.name.startswith(".blob.bin.") and p.name.endswith(TMP_SUFFIX) for p in others), others
        leftovers += len(others)
        assert sorted(remove_temp_files(tmp_path)) == sorted(others)
        assert list(tmp_path.iterdir()) == [target]
    print(f"{leftovers} temp files left by 4 kills, all removed")


TRACE_SCENE = {
    "name": "traced resume test",
    "membrane": {"tension": 0.02},
    "coat": {"area": 15000, "spontaneous_curvature": 0.02},
    "scan": {"parameter": "coat.area", "start": 15000, "stop": 31416, "steps": 60, "method": "trace",
             "stop_when": {"neck_radius_below": 5}},
    "mesh": {"intervals": 60},
    "solver": {"accuracy": None},
}


@pytest.fixture(scope="module")
def traced_reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("traced")
    cfg = write_cfg(d, TRACE_SCENE)
    assert run(cfg, d / "out") == 0
    held = [r["flag"] for r in table(d / "out")]
    # the trace switches control (coat height -> collar radius -> free) and passes both folds
    assert len(set(held)) == 3, set(held)
    assert len(json.loads((d / "out" / "run.json").read_text())["folds"]) == 2
    return cfg, d / "out"


@pytest.mark.parametrize("where", ["first_point", "before_switch", "after_switch", "free"])
def test_traced_run_resumes_to_the_uninterrupted_result(traced_reference, tmp_path, where):
    """A trace killed anywhere (before a fold, across the switch of control, on the free
    closed branch) resumes from its step records to the same rows, profiles, folds and barriers."""
    cfg, ref = traced_reference
    held = [r["flag"].partition(";")[0] for r in table(ref)]       # "held: <what>[; flags]"
    collar = held.index("held: collar mean radius")
    free = held.index("held: nothing (free continuation)")
    n = {"first_point": 1, "before_switch": collar - 1, "after_switch": collar + 1, "free": free + 1}[where]
    out = copy_killed_after(ref, tmp_path / "out", n)
    assert run(cfg, out, "--resume") == 0
    assert_same_run(out, ref)
    ja, jb = (json.loads((d / "run.json").read_text()) for d in (out, ref))
    assert json.dumps(ja["barriers"]) == json.dumps(jb["barriers"])


def test_step_records_hold_only_what_resume_needs(reference):
    """A record keeps the Solution's raw NLP data and the JSON of row, meta and loop state;
    the arrays of the Solution and the profile are rebuilt from them (bit for bit, above)."""
    _, ref = reference
    p = ref / "checkpoints" / "step_00010.npz"
    with np.load(p) as z:
        assert set(z.files) == {"w", "lam_g", "lam_x", "p", "solution", "record", "scan_value"}
        raw = sum(z[k].nbytes for k in z.files)
    assert p.stat().st_size < raw + 4096      # the arrays and the JSON, nothing else


def test_folders_written_before_a_later_key_still_resume_and_keep_their_hash():
    """A key added after folders were written (casmem.model.config.LATER_KEYS: vesicle.symmetric,
    sweep.branches) at its default is no difference: a run folder's config from before it (the
    key absent) resumes, and a sweep case's hash is the one it had (the key left out)."""
    import copy
    from casmem.io.records import config_differences
    from casmem.model import config as cfgmod
    from casmem.sweeps.plan import config_hash
    now = cfgmod.resolve({"name": "x"})
    before = copy.deepcopy(now)
    del before["vesicle"]["symmetric"], before["sweep"]["branches"]
    assert config_differences(before, now) == []
    assert config_hash(now) == config_hash(before)
    ves = cfgmod.resolve({"name": "x", "geometry": "vesicle"})
    old = copy.deepcopy(ves)
    del old["vesicle"]["symmetric"]
    held = cfgmod.resolve({"name": "x", "geometry": "vesicle", "vesicle": {"symmetric": True}})
    assert config_differences(old, ves) == [] and config_hash(old) == config_hash(ves)
    assert config_differences(old, held) == ["vesicle.symmetric: '(absent)' in the run, True now"]
    assert config_hash(held) != config_hash(old)            # away from its default it is a new config
