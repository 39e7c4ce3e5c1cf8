"""casmem sweep on vesicles: sweep.branches (one case per axis value and branch), the transition
lines between branches (lines.csv), the figures, and the fold lines of sweep.fold_curves."""
import copy
import csv
import json
import math

import numpy as np
import pytest

import casmem
from casmem.cli import main
from casmem.model import config as cfgmod
from casmem.pipeline import sweep as sw
from casmem.sweeps.vesicle_lines import compare, crossings, first_branch, transition_lines

R0 = 100.0
AREA = 4.0 * math.pi * R0 ** 2
BASE = {"name": "vesicle sweep", "geometry": "vesicle", "vesicle": {"reduced_volume": 0.7},
        "mesh": {"intervals": 60}, "solver": {"error_every": 0},
        "scan": {"parameter": "vesicle.reduced_volume", "start": 0.7, "stop": 0.6, "steps": 11},
        "sweep": {"x": {"key": "membrane.spontaneous_curvature", "start": 0.0, "stop": 0.0, "steps": 1},
                  "branches": {"prolate": {"vesicle.start_shape": "prolate"},
                               "oblate": {"vesicle": {"start_shape": "oblate"}}},
                  "workers": 2}}


def raw(**sweep):
    r = copy.deepcopy(BASE)
    r["sweep"].update(sweep)
    return r


# ------------------------------------------------------------------ the config
@pytest.mark.parametrize("branches,words", [
    ([1, 2], "sweep.branches: expected a mapping"),
    ({}, "sweep.branches: an empty mapping"),
    ({"two words": {}}, "sweep.branches: the label 'two words' is not a plain name"),
    ({3: {}}, "sweep.branches: the label 3 is not a plain name"),
    ({"a": 5}, "sweep.branches.a: expected a mapping of dotted keys"),
    ({"a": {"vesicle.start_shap": "oblate"}}, "sweep.branches.a: vesicle.start_shap: unknown key; did you mean "
                                             "vesicle.start_shape?"),
    ({"a": {}, "b": {"vesicle.start_shape": "cube"}}, "sweep.branches.b: vesicle.start_shape: 'cube' is not allowed"),
    ({"a": {"scan.steps": 0}}, "sweep.branches.a: scan.steps: 0 is out of range"),
    ({"a": {"membrane.tension": 0.1}}, "sweep.branches.a: membrane.tension: set, but geometry is vesicle"),
    ({"a": {"sweep.workers": 1}}, "sweep.branches.a: sweep.workers is the sweep's, not a branch's"),
    ({"a": {"output.dir": "x"}}, "sweep.branches.a: output.dir is the sweep's"),
    ({"a": {"membrane.spontaneous_curvature": 0.01}}, "sweep.branches.a: membrane.spontaneous_curvature is a sweep "
                                                      "axis"),
    ({"a": {"vesicle": 5}}, "sweep.branches.a: vesicle: expected a mapping of its keys"),
])
def test_bad_branches_are_named(branches, words):
    with pytest.raises(cfgmod.ConfigError) as exc:
        cfgmod.resolve(raw(branches=branches))
    assert str(exc.value).startswith(words), str(exc.value)


def test_branches_on_a_patch_and_without_an_axis_are_refused():
    patch = {"scan": {"parameter": "coat.area", "start": 500, "stop": 3000, "steps": 4},
             "sweep": {"branches": {"a": {}}}}
    with pytest.raises(cfgmod.ConfigError, match=r"^sweep.branches: set, but geometry is patch"):
        cfgmod.resolve(patch)
    r = raw()
    r["sweep"]["x"] = {"key": None}
    with pytest.raises(cfgmod.ConfigError, match=r"^sweep.branches: needs sweep.x.key"):
        cfgmod.resolve(r)


def test_fold_curves_on_a_vesicle_sweep_need_a_traced_branch_in_c():
    untraced = raw(fold_curves=True)
    untraced["sweep"]["x"].update(stop=0.001, steps=2)
    with pytest.raises(cfgmod.ConfigError, match="no branch is a trace in vesicle.reduced_volume"):
        cfgmod.resolve(untraced)
    traced = raw(fold_curves=True, branches={"pear": {"scan.method": "trace", "vesicle.start_shape": "pear"}})
    traced["sweep"]["x"].update(start=0.012, stop=0.0135, steps=2)
    assert cfgmod.resolve(traced)["sweep"]["fold_curves"] is True
    other = copy.deepcopy(traced)
    other["sweep"]["x"] = {"key": "vesicle.area", "start": AREA, "stop": 1.1 * AREA, "steps": 2}
    with pytest.raises(cfgmod.ConfigError, match="continued in membrane.spontaneous_curvature"):
        cfgmod.resolve(other)
    one = copy.deepcopy(traced)
    one["sweep"]["x"]["steps"] = 1
    with pytest.raises(cfgmod.ConfigError, match="needs sweep.x.steps >= 2"):
        cfgmod.resolve(one)


def test_a_bad_branch_is_exit_2_without_a_traceback(tmp_path, capsys):
    import yaml
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(raw(branches={"oblate": {"vesicle.start_shape": "disc"}})))
    code = main(["sweep", str(p), "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2 and "Traceback" not in out + err
    assert "sweep.branches.oblate: vesicle.start_shape: 'disc' is not allowed" in err
    assert not (tmp_path / "o").exists()


def test_no_branches_keeps_the_case_names_and_configs():
    """Without sweep.branches a vesicle sweep's cases are those of before (names, configs, hashes),
    so an old sweep folder resumes; with them each case carries its branch."""
    from casmem.sweeps.plan import plan
    plain = cfgmod.resolve(raw(branches=None))
    cases = plan(plain, "/tmp/nowhere")
    assert [c.name for c in cases] == ["0"] and cases[0].branch is None
    ref = cfgmod.resolve(plain, {"membrane.spontaneous_curvature": 0.0})
    assert {k: v for k, v in cases[0].cfg.items() if k not in ("name", "output")} == \
        {k: v for k, v in ref.items() if k not in ("name", "output")}
    two = plan(cfgmod.resolve(raw()), "/tmp/nowhere")
    assert [(c.name, c.branch, c.cfg["vesicle"]["start_shape"]) for c in two] == \
        [("prolate_0", "prolate", "prolate"), ("oblate_0", "oblate", "oblate")]
    assert two[0].hash != two[1].hash and two[0].cfg["sweep"]["branches"] is None


# ------------------------------------------------------------------ the crossing finder
def rows(vs, f, branch="stable", **at):
    """Synthetic summary rows of a branch e = f(v); `at` maps an index to extra fields."""
    out = [{"reduced_volume": repr(float(v)), "energy_reduced": repr(float(f(v))), "status": "ok", "flag": "",
            "branch": branch,
            "neck_radius_nm": "", "pole_curvatures_per_nm": "0.01 0.01", "reduced_spontaneous_curvature": "0.0",
            "membrane_spontaneous_curvature_per_nm": "0.0"} for v in vs]
    for i, extra in at.items():
        out[int(i)].update(extra)
    return out


def test_crossing_of_two_synthetic_branches_is_the_closed_form_root():
    """e_a = 1 + v^2 and e_b = 1.2 + v / 2 cross at v = (1/2 + sqrt(1/4 + 4/5)) / 2 (the quadratic's
    root); on rows 0.01 apart the splines put it there to 1e-7."""
    vs = np.round(np.arange(0.99, 0.5, -0.01), 6)
    a, b = first_branch(rows(vs, lambda v: 1 + v * v)), first_branch(rows(vs, lambda v: 1.2 + v / 2))
    truth = (0.5 + math.sqrt(0.25 + 0.8)) / 2
    (v, e), = crossings(a, b)
    assert abs(v - truth) < 1e-7 and abs(e - (1 + truth ** 2)) < 1e-6
    assert compare(a, b, ("a", "b"))[0] == "crossing"


def test_only_the_rows_before_the_first_jump_or_fold_are_a_branch():
    vs = np.round(np.arange(0.99, 0.5, -0.01), 6)
    # the second run jumps at v = 0.80 onto a branch far below: no crossing there, none after it
    jumped = rows(vs, lambda v: 1.2 + v / 2 if v > 0.805 else 0.0, **{"19": {"flag": "jump"}})
    b = first_branch(jumped)
    assert b["v"][0] == pytest.approx(0.81) and b["v"][-1] == pytest.approx(0.99)
    a = first_branch(rows(vs, lambda v: 1 + v * v))
    st, xs, note = compare(a, b, ("a", "b"))
    assert st == "no crossing" and not xs and note.startswith("b is lower on v 0.81..0.99")
    # a trace past its fold: the unstable branch's rows are not the stable one's
    traced = rows(vs, lambda v: 1 + v * v) + rows([0.6, 0.61, 0.62], lambda v: 5.0, branch="unstable")
    assert len(first_branch(traced)["v"]) == len(vs)


def test_pairs_without_a_crossing_are_rows_with_their_status():
    vs = np.round(np.arange(0.99, 0.5, -0.01), 6)
    recs = [{"case": f"{b}_0", "branch": b, "axes": {"membrane.spontaneous_curvature": 0.0},
             "classification": "failed" if b in ("q", "failed") else "open"}
            for b in ("p", "q", "same", "high", "failed")]
    data = {"p": rows(vs, lambda v: 1 + v * v), "q": rows(vs, lambda v: 1.2 + v / 2),
            "same": rows(vs, lambda v: 1 + v * v + 1e-9 * math.sin(50 * v)),     # the p branch, solver noise apart
            "high": rows(np.round(np.arange(0.45, 0.3, -0.01), 6), lambda v: 3.0), "failed": []}
    out = transition_lines(recs, lambda r: data[r["branch"]])
    st = {r["pair"]: r["status"] for r in out}       # (a failed case's rows count: q's)
    assert len(out) == 10 and st["p/q"] == "crossing" and st["p/same"] == "same branch"
    assert st["q/same"] == "repeated" and st["p/high"] == "no common range"    # (p/q's crossing again)
    pq, qs = (next(r for r in out if r["pair"] == k) for k in ("p/q", "q/same"))
    assert qs["v"] == pytest.approx(pq["v"], abs=1e-6) and qs["lowest"] is None
    assert all(st[f"{x}/failed"] == "missing" for x in ("p", "q", "same", "high"))
    assert all(r["v"] is None for r in out if r["status"] not in ("crossing", "repeated"))
    assert {r["c0"] for r in out} == {0.0}


# ------------------------------------------------------------------ a real sweep
def independent_d_pro_obl():
    """D^{pro/obl} at c0 = 0 from separate solves (casmem.solve, each from its own spheroid, on 120
    intervals) at v = 0.650 and 0.652: the bracket and the root of the chord."""
    def e(v, shape):
        eq = casmem.solve({"geometry": "vesicle", "vesicle": {"reduced_volume": v, "start_shape": shape},
                           "mesh": {"intervals": 120}, "solver": {"error_every": 0}})
        assert eq.success, eq.message
        return eq.row()["energy_reduced"]
    vs = (0.650, 0.652)
    d = [e(v, "prolate") - e(v, "oblate") for v in vs]
    assert d[0] > 0 > d[1]                     # the prolate is lower above the crossing
    return vs, vs[0] - d[0] * (vs[1] - vs[0]) / (d[1] - d[0])


def test_a_two_branch_sweep_finds_d_pro_obl_and_resumes(tmp_path):
    """prolate and oblate at c0 = 0 on 60 intervals, rows 0.01 apart: their crossing (lines.csv)
    against separate solves on 120 intervals that bracket it in [0.650, 0.652] (SBL quote ~0.65;
    docs/vesicles.md: 0.6511), to 5e-5 of their chord's root; then a rerun computes nothing and
    writes the same lines."""
    cfg = cfgmod.resolve(raw())
    out = tmp_path / "sw"
    res = sw.run_sweep(cfg, out, log=lambda s: None)
    assert res.status == "finished" and res.computed == 2
    assert {p.name for p in res.plots} == {"phase_diagram.png", "branches.png"}
    lines = list(csv.DictReader(open(out / "lines.csv")))
    (row,) = lines
    assert (row["pair"], row["status"], float(row["c0"])) == ("prolate/oblate", "crossing", 0.0)
    v = float(row["v"])
    vs, root = independent_d_pro_obl()
    assert vs[0] < v < vs[1] and abs(v - root) < 5e-5          # (measured: 5.5e-6)
    table = list(csv.DictReader(open(out / "sweep.csv")))
    assert [r["branch"] for r in table] == ["prolate", "oblate"] and table[0]["case"] == "prolate_0"
    assert json.loads((out / "cases" / "oblate_0" / "case.json").read_text())["branch"] == "oblate"
    before = (out / "lines.json").read_text()
    again = sw.run_sweep(cfg, out, plots=False, log=lambda s: None)
    assert (again.computed, again.skipped) == (0, 2)
    assert json.loads((out / "lines.json").read_text()) == json.loads(before)
    assert again.lines[0]["v"] == pytest.approx(v, abs=0)


def test_no_plots_writes_no_figures(tmp_path):
    r = raw()
    r["scan"].update(start=0.7, stop=0.66, steps=5)
    res = sw.run_sweep(cfgmod.resolve(r), tmp_path / "sw", plots=False, log=lambda s: None)
    assert res.status == "finished" and not list((tmp_path / "sw").glob("*.png"))
    assert (tmp_path / "sw" / "lines.csv").exists()


# ------------------------------------------------------------------ fold lines (M^pear)
PEAR = {"name": "pear fold line", "geometry": "vesicle", "vesicle": {"reduced_volume": 0.75, "start_shape": "pear"},
        "mesh": {"intervals": 160}, "solver": {"error_every": 0},
        "scan": {"parameter": "vesicle.reduced_volume", "start": 0.75, "stop": 0.85, "steps": 21, "method": "trace"},
        "sweep": {"x": {"key": "membrane.spontaneous_curvature", "start": 0.012, "stop": 0.0135, "steps": 2},
                  "fold_curves": True, "workers": 2}}


@pytest.mark.slow
def test_a_fold_line_sweep_meets_a_separate_trace_and_is_reused(tmp_path):
    """sweep.fold_curves on a pear trace over c0 = 2.4, 2.7: the fold line (M^pear) seeded by the
    c0 = 2.4 case; its point at c0 = 2.4 against a separate trace there (the tracer's own fold,
    casmem.scan) to 1e-6 in v (scripts/vesicle_fold_line.py: 0.8016); a rerun reuses the line."""
    cfg = cfgmod.resolve(PEAR)
    out = tmp_path / "pear"
    log = []
    res = sw.run_sweep(cfg, out, log=log.append)
    assert res.status == "finished"
    (row,) = res.fold_lines
    assert row["status"] == "ok", row["message"]
    assert row["seed_c0"] == pytest.approx(2.4) and row["stop_c0"] == pytest.approx(2.7)
    assert row["first_c0"] == pytest.approx(2.4) and row["last_c0"] == pytest.approx(2.7, abs=1e-9)
    fold = next(f for f in casmem.scan({k: v for k, v in PEAR.items() if k != "sweep"},
                                       set={"membrane.spontaneous_curvature": 0.012}).folds
                if f.kind == "traced" and f.turn == "maximum")
    assert abs(row["first_v"] - fold.value) < 1e-6 and abs(fold.value - 0.8016) < 1e-4
    assert (out / "fold_lines.csv").exists() and (out / "phase_diagram.png").exists()
    again = sw.run_sweep(cfg, out, plots=False, log=log.append)
    assert again.computed == 0 and again.fold_lines[0]["seconds"] == row["seconds"]
    assert any("fold lines: 1 traced branch(es), 1 done earlier" in s for s in log)


def test_vesicle_cases_are_classified_as_walks_not_buds():
    """A vesicle's case is no bud on a patch (closed / snapthrough / open): continued, turned (a
    traced fold), jumped (a bracketed one), budded (the neck stop), ended (the branch could not
    be followed to the last value; its rows kept), failed (nothing converged)."""
    from casmem.sweeps.classify import VESICLE_CLASSES, counts, summarize
    from casmem.solvers.outcomes import Stop, StopReason

    def row(v, msg="converged"):
        return {"coat_area_nm2": "", "scan_value": v, "neck_radius_nm": "", "tip_curvature_per_nm": 0.01,
                "tip_height_nm": 100.0, "energy_total_kBT": 1.0, "message": msg}
    rows = [row(0.9), row(0.8), row(0.7)]
    cls = lambda conv, folds=(), stop=None: summarize(rows, conv, list(folds), stop, 0.0,     # noqa: E731
                                                      vesicle=True)["classification"]
    traced = {"kind": "traced", "value": 0.8, "turn": "maximum"}
    bracketed = {"kind": "bisection", "value": 0.75, "value_last_on_branch": 0.8, "value_first_after_jump": 0.7,
                 "tip_curvature_before_per_nm": 0.01, "tip_curvature_after_per_nm": -0.01}
    assert cls([True] * 3) == "continued"
    assert cls([True] * 3, [traced]) == "turned"
    assert cls([True] * 3, [bracketed]) == "jumped"
    assert cls([True] * 3, stop=Stop(StopReason.NECK, "neck below 2 nm at 0.7")) == "budded"
    assert cls([True, True, False]) == "ended"
    assert cls([True] * 3, [traced], Stop(StopReason.STALLED, "cannot be continued")) == "ended"
    assert cls([False] * 3) == "failed"
    got = summarize([], [], [], Stop(StopReason.NO_START, "no solution from the stomatocyte start shape"), 0.0,
                    vesicle=True)
    assert got["classification"] == "failed" and "stomatocyte start shape" in got["reason"]
    assert list(counts([{"classification": "ended"}, {"classification": "failed"}])) == list(VESICLE_CLASSES)
