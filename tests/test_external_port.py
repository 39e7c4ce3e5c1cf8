"""`casmem check --external` on imitations of real third-party output (issue 12).

The files come from scripts/external_port_csvs.py (made once per module): a "port" solves the
paper's area-form equations with scipy solve_bvp from r = 0.002 nm, where it imposes psi = 0
(and x = eps, l = 0), the paper's pole conditions taken literally, which leaves a regularizing
hole (psi = h (r - eps^2/r)) in its first nodes; its output is written as a port would: its own
nodes (pole first with a header; edge first without), a 2,001-point grid uniform in arc length
(header r,z; edge first, space separated, without), and two wrong shapes (z x 1.02, a 3 nm
bump). The truth is casmem's own shape-equation BVP (casmem.verify.bvp, paper edge).
"""
from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from casmem.cli import main

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "external_port_csvs.py"
SCENE = {"membrane.tension": 0.02, "coat.area": 16000.0}


def _script():
    spec = importlib.util.spec_from_file_location("external_port_csvs", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    return _script().write_port_csvs(tmp_path_factory.mktemp("port"), "mid16k", SCENE)


def check(made, kind, *extra, edge="paper"):
    out = made["config"].parent / f"{kind}{'-'.join(('',) + extra)}.check.csv"
    args = ["check", str(made["config"]), "--external", str(made["files"][kind]), "--out", str(out), *extra]
    code = main(args + (["--edge", edge] if edge else []))
    return code, (next(csv.DictReader(open(out))) if out.exists() else None)


def test_the_port_has_a_hole(made):
    """The imitation is faithful: the first nodes sit in the hole (psi(eps) = 0), where a
    parabola through the first five points reads H(0) wrong by most of it (the issue: 97 %)."""
    R0 = made["dim"].R0
    r, z = made["port"].y[0] * R0, made["port"].y[1] * R0
    assert r[0] == pytest.approx(0.002) and np.all(r[:5] < 0.01)
    b = np.linalg.lstsq(np.vstack([np.ones(5), r[:5] ** 2]).T, z[:5], rcond=None)[0][1]
    assert abs(2 * b / made["truth_H0_per_nm"] - 1) > 0.5
    assert 800 < len(r) < 5000                # a solve_bvp mesh (measured 1,044 nodes)
    # the uniform grid is coarser than the coat edge is wide: its knots must adapt
    assert made["uniform_spacing_nm"] > 0.5 * made["coat_edge_width_nm"]


@pytest.mark.parametrize("kind", ["port", "port-edgefirst", "uniform", "uniform-edgefirst"])
def test_correct_exports_are_consistent(made, kind):
    code, row = check(made, kind)
    assert code == 0 and row["verdict"] == "consistent", row["reasons"]
    # measured: 4.8e-6 (port nodes), 5.0e-6 (uniform grid); the port itself is ~4e-6 off (tol 1e-4)
    assert abs(float(row["H0_per_nm"]) / made["truth_H0_per_nm"] - 1) < 1e-4
    assert "regularizing hole" in row["orientation"] and "skipped" in row["orientation"]
    assert ("edge first" in row["orientation"]) == kind.endswith("edgefirst")
    assert float(row["distance_max_nm"]) < 0.01 and row["edge_condition"] == "paper"
    # measured force balance 8e-5 (port) and 1.6e-4 (uniform; 4e-2 with knots every third point)
    assert float(row["force_balance_max_rel"]) < 2e-3
    if kind.startswith("uniform"):
        assert "across the coat edge" in row["spline"]


@pytest.mark.parametrize("kind", ["scaled", "bump"])
def test_wrong_shapes_are_far_off(made, kind):
    code, row = check(made, kind)
    assert code == 1 and row["verdict"] == "far off"
    assert float(row["distance_max_nm"]) > 1.0 and float(row["force_balance_max_rel"]) > 0.5


def test_nothing_to_compare_is_unchecked(made):
    code, row = check(made, "port", "--set", "solver.max_iter=1")
    assert code == 3 and row["verdict"] == "unchecked" and "no casmem solution" in row["reasons"]


def test_edge_is_honoured(made):
    """With the natural edge the same correct file is still consistent (the edge condition moves
    this bud by far less than the thresholds) but casmem's solution, and the tension field,
    change: H(0) against casmem differs by the edge-condition gap, not by the port's error."""
    code, row = check(made, "port", edge="natural")
    _, own = check(made, "port")
    assert code == 0 and row["edge_condition"] == "natural" and own["edge_condition"] == "paper"
    assert abs(float(own["dH0_rel"])) < 2e-5 < abs(float(row["dH0_rel"]))


def test_at_outside_the_scan_and_edge_both_are_refused(made, capsys):
    cfg = made["config"].parent / "scan.yaml"
    cfg.write_text("name: port scan\nmembrane: {tension: 0.02}\ncoat: {area: 10000}\n"
                   "scan: {parameter: coat.area, start: 10000, stop: 16000, steps: 3}\n")
    ext = str(made["files"]["port"])
    assert main(["check", str(cfg), "--external", ext, "--at", "20000"]) == 2
    assert "outside the config's scan" in capsys.readouterr().err
    assert main(["check", str(cfg), "--external", ext, "--at", "16000", "--edge", "both"]) == 2
    assert "--edge both" in capsys.readouterr().err
