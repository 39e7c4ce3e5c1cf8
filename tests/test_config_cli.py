"""Config validation messages, the commented default, and end-to-end CLI runs."""
import csv
import json
import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from casmem.model import config as cfgmod
from casmem.cli import main


@pytest.mark.parametrize("raw,key,words", [
    ({"membrane": {"bending_rigidity": -1}}, "membrane.bending_rigidity", "(0, 100000]"),
    ({"membrane": {"tension": "high"}}, "membrane.tension", "expected a number"),
    ({"membrane": {"tenson": 0.1}}, "membrane.tenson", "unknown key; did you mean membrane.tension"),
    ({"coat": {"area": 1e7}}, "coat.area", "not smaller than the patch area"),
    ({"scan": {"parameter": "coat.area", "start": 1}}, "scan.stop", "required"),
    ({"scan": {"parameter": "coat.colour", "start": 1, "stop": 2}}, "scan.parameter", "cannot be scanned"),
    ({"scan": {"parameter": "coat.area", "start": 100, "stop": 1e7}}, "scan.stop", "reaches the patch area"),
    ({"scan": {"parameter": "membrane.tension", "start": -1, "stop": 1}}, "membrane.tension", "out of range"),
    ({"load": {"type": "push"}}, "load.type", "one of tip_pull, coat_pull, collar_pinch"),
    ({"mesh": {"intervals": 2.5}}, "mesh.intervals", "expected an integer"),
    ({"colour": {}}, "colour", "unknown section"),
])
def test_bad_config_names_key_and_range(raw, key, words):
    with pytest.raises(cfgmod.ConfigError) as exc:
        cfgmod.resolve(raw)
    msg = str(exc.value)
    assert msg.startswith(key), msg
    assert words in msg, msg


def test_default_config_roundtrips():
    text = cfgmod.default_yaml()
    parsed = yaml.safe_load(text)
    assert cfgmod.resolve(parsed) == cfgmod.resolve({})


def test_cli_config_error_is_a_message_not_a_traceback(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("membrane: {tension: -3}\n")
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "membrane.tension" in err and "out of range" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()   # nothing solved, nothing written


def _run(tmp_path, cfg, *extra):
    p = tmp_path / "scene.yaml"
    p.write_text(yaml.safe_dump(cfg))
    out = tmp_path / "out"
    code = main(["run", str(p), "--out", str(out), "--quiet", *extra])
    rows = list(csv.DictReader(open(out / "summary.csv")))
    meta = json.loads((out / "run.json").read_text())
    return code, rows, meta, out


def test_run_writes_contract_outputs(tmp_path):
    cfg = {"name": "tiny", "membrane": {"tension": 0.02},
           "coat": {"area": 2000, "spontaneous_curvature": 0.02},
           "scan": {"parameter": "coat.area", "start": 2000, "stop": 4000, "steps": 3},
           "mesh": {"intervals": 40}}
    code, rows, meta, out = _run(tmp_path, cfg)
    assert code == 0
    assert [r["status"] for r in rows] == ["ok"] * 3
    for col in ("step", "scan_value", "coat_area_nm2", "tip_curvature_per_nm", "neck_radius_nm",
                "energy_bending_H2_kBT", "force_pN", "branch", "solve_seconds"):
        assert col in rows[0]
    assert np.allclose([float(r["coat_area_nm2"]) for r in rows], [2000, 3000, 4000])
    assert meta["energy_convention"].startswith("W = k (H - C)^2")
    assert meta["versions"]["casadi"] and re.match(r"\d+\.\d+", meta["versions"]["ipopt"]), meta["versions"]
    assert len(meta["steps"]) == 3 and meta["finished"]
    prof = np.load(out / "profiles.npz")
    assert prof["r_nm"].shape[0] == 3
    for png in ("profiles.png", "tip_curvature.png", "energies.png"):
        assert (out / png).stat().st_size > 1000


def test_failed_solve_is_recorded_as_data(tmp_path):
    """An impossible iteration budget: every step fails, with a status and a message."""
    cfg = {"name": "starved", "coat": {"area": 5000},
           "scan": {"parameter": "coat.area", "start": 5000, "stop": 6000, "steps": 2},
           "mesh": {"intervals": 40}, "solver": {"max_iter": 1, "max_halvings": 0}}
    code, rows, meta, out = _run(tmp_path, cfg)
    assert code == 3                                   # nothing converged: its own exit code
    assert rows and all(r["status"] == "failed" for r in rows)
    assert not list(out.glob("*.png"))                 # and no empty plots
    assert all("IPOPT" in r["message"] or "flat start" in r["message"] for r in rows)


def test_console_entry_point_prints_default_config():
    res = subprocess.run([sys.executable, "-m", "casmem", "config"], capture_output=True, text=True)
    assert res.returncode == 0 and "membrane:" in res.stdout and "edge_sharpness" in res.stdout
