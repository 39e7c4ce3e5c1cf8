"""The transition lines of a vesicle sweep (sweep.branches): at each axis value, the reduced
volume v where two branches' energies e = E / (8 pi kappa) are equal (Seifert, Berndl &
Lipowsky 1991: D^{pro/obl}, D^{sto}, ...), from the cases' rows (summary.csv).

A branch is a run's converged rows before its first jump (a run that jumps lands on another
branch) or its first change of `branch` (a trace past its fold is on the unstable branch), one
row per v. Crossings are the roots of the difference of the two branches' energies, each a
cubic spline through its rows (at steps of 0.01 in v the spline's error is ~1e-7 in e), on
their common range of v. Two runs whose energies agree to SAME_TOL over all of it are one
branch (e.g. nested spheres that relax to the oblate discocyte), not a transition.
"""
from __future__ import annotations

import math
from itertools import combinations
from typing import Callable, Optional

import numpy as np

# two branches closer than this in e are the same branch there (a sign change of their
# difference below it is the solver's noise, not a crossing)
SAME_TOL = 1e-6

STATUSES = {
    "crossing": "the two branches' energies are equal at v (one row per crossing); lowest: no other branch "
                "computed at these axis values is below it there (a transition of the lowest branch; false: "
                "between metastable branches)",
    "no crossing": "both branches span a common range of v and neither crosses the other there (note: which is lower)",
    "no common range": "the two branches' ranges of v do not overlap",
    "same branch": f"the two runs' energies agree to {SAME_TOL:g} in e over their common range: one branch",
    "missing": "a case has fewer than 4 converged rows before its first jump (or none: it failed)",
    "repeated": "a crossing with a run that is another run's branch at these axis values (same branch): that "
                "run's crossing again (v and e kept; not drawn)",
}


def num(r: dict, k: str) -> float:
    """A row's number (nan if missing or not a number)."""
    try:
        return float(r.get(k, ""))
    except (TypeError, ValueError):
        return math.nan


def first_branch(rows) -> Optional[dict]:
    """The converged rows before the first jump (a jump lands on another branch) or the first
    change of the `branch` column (a traced fold), as arrays (v, e, neck nm, pole curvature 1, 2),
    sorted in v; None if there are none."""
    out, kind = [], None
    for r in rows:
        if "jump" in (r.get("flag") or "") or r.get("status") not in ("ok", "acceptable"):
            if out:
                break
            continue
        b = r.get("branch") or "stable"
        if kind is not None and b != kind:
            break
        kind = b
        h = (r.get("pole_curvatures_per_nm") or "nan nan").split()
        out.append((num(r, "reduced_volume"), num(r, "energy_reduced"), num(r, "neck_radius_nm"),
                    float(h[0]), float(h[1]), b))
    out.sort(key=lambda t: t[0])
    # one row per v: a trace's first row repeats the previous run's last, and two points a hair
    # apart in v make the spline through them swing wildly
    out = [t for i, t in enumerate(out) if i == 0 or t[0] - out[i - 1][0] > 1e-6]
    if not out:
        return None
    a = np.array([t[:5] for t in out], float)
    return {"v": a[:, 0], "e": a[:, 1], "neck": a[:, 2], "h1": a[:, 3], "h2": a[:, 4],
            "branch": [t[5] for t in out]}


def _splines(a: dict, b: dict):
    from scipy.interpolate import CubicSpline
    return CubicSpline(a["v"], a["e"]), CubicSpline(b["v"], b["e"])


def crossings(a, b) -> list:
    """[(v, e)] where the energies of branches a and b are equal (cubic splines on their common
    range; sign changes of a difference below SAME_TOL are not crossings)."""
    from scipy.optimize import brentq
    if a is None or b is None or len(a["v"]) < 4 or len(b["v"]) < 4:
        return []
    lo, hi = max(a["v"][0], b["v"][0]), min(a["v"][-1], b["v"][-1])
    if hi <= lo:
        return []
    fa, fb = _splines(a, b)
    g = lambda v: float(fa(v) - fb(v))
    t = np.linspace(lo, hi, 400)
    d = np.array([g(x) for x in t])
    out = []
    for i in np.nonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)[0]:
        if max(abs(d[i]), abs(d[i + 1])) < SAME_TOL:
            continue
        v = brentq(g, t[i], t[i + 1], xtol=1e-12)
        out.append((v, float(fa(v))))
    return out


def compare(a, b, names=("a", "b")) -> tuple:
    """(status, [(v, e)] crossings, note) of two branches (first_branch's dicts or None)."""
    short = [n for n, x in zip(names, (a, b)) if x is None or len(x["v"]) < 4]
    if short:
        return "missing", [], " and ".join(short) + " has fewer than 4 converged rows before its first jump"
    lo, hi = max(a["v"][0], b["v"][0]), min(a["v"][-1], b["v"][-1])
    if hi <= lo:
        return "no common range", [], ""
    xs = crossings(a, b)
    if xs:
        return "crossing", xs, ""
    fa, fb = _splines(a, b)
    d = fa(np.linspace(lo, hi, 400)) - fb(np.linspace(lo, hi, 400))
    if np.max(np.abs(d)) < SAME_TOL:
        return "same branch", [], f"max |e_{names[0]} - e_{names[1]}| = {np.max(np.abs(d)):.1e}"
    low = names[0] if np.median(d) < 0 else names[1]
    return "no crossing", [], f"{low} is lower on v {lo:.4g}..{hi:.4g}"


def lower_branches(v: float, e: float, others: dict) -> list:
    """The labels of `others` ({label: branch}) whose energy at v, inside their range, is below e
    (by more than SAME_TOL): a crossing above another branch is between metastable branches."""
    from scipy.interpolate import CubicSpline
    out = []
    for name, x in others.items():
        if x is not None and len(x["v"]) >= 4 and x["v"][0] <= v <= x["v"][-1]:
            if float(CubicSpline(x["v"], x["e"])(v)) < e - SAME_TOL:
                out.append(name)
    return out


def _range(x) -> Optional[str]:
    return None if x is None else f"{x['v'][0]:.6g}..{x['v'][-1]:.6g}"


def transition_lines(recs: list, rows_of: Callable[[dict], list]) -> list:
    """One row per crossing (or per pair without one, its status saying why) of every two branches
    at the same axis values: the sweep records `recs` (in case order) and `rows_of(record)`, the
    case's summary rows ([] if unreadable)."""
    groups: dict = {}
    for r in recs:
        if r.get("branch") is not None:
            groups.setdefault(tuple((r.get("axes") or {}).items()), []).append(r)
    out = []
    for axes, rs in groups.items():
        # (a failed case's converged rows are still its branch: e.g. an oblate that loses its
        # stability before the scan's end)
        rows = {r["branch"]: rows_of(r) for r in rs}
        cases = {r["branch"]: r for r in rs}
        br = {k: first_branch(v) for k, v in rows.items()}
        start = len(out)
        for a, b in combinations(list(cases), 2):
            status, xs, note = compare(br[a], br[b], (a, b))
            first = next((x for x in rows[a] + rows[b] if math.isfinite(num(x, "reduced_spontaneous_curvature"))), {})
            base = {"branch_a": a, "branch_b": b, "pair": f"{a}/{b}", "case_a": cases[a]["case"],
                    "case_b": cases[b]["case"], "axes": dict(axes),
                    "spontaneous_curvature_per_nm": num(first, "membrane_spontaneous_curvature_per_nm"),
                    "c0": num(first, "reduced_spontaneous_curvature"),
                    "v_range_a": _range(br[a]), "v_range_b": _range(br[b]), "status": status, "note": note}
            if not xs:
                out.append(dict(base, v=None, e=None, crossing=None, lowest=None))
            for k, (v, e) in enumerate(xs):
                low = lower_branches(v, e, {n: x for n, x in br.items() if n not in (a, b)})
                out.append(dict(base, v=float(v), e=float(e), crossing=f"{k + 1} of {len(xs)}", lowest=not low,
                                note="; ".join(filter(None, [note] + ([f"metastable: {', '.join(low)} lower"]
                                                                      if low else [])))))
        _same_branch_notes(out[start:])
    return out


def _same_branch_notes(rows: list) -> None:
    """A crossing with a run that is an earlier run's branch ("same branch" at these axis values)
    repeats the earlier one's crossing: status "repeated", not a transition of its own (the
    nested spheres of c0 = 0.5 relax to the oblate; their crossing with the prolate is D^{pro/obl},
    not a D^{pro/sto})."""
    same = [(r["branch_a"], r["branch_b"]) for r in rows if r["status"] == "same branch"]
    for r in rows:
        for x, y in same:           # (y: the later label, the run that landed on x's branch)
            if r["status"] == "crossing" and y in (r["branch_a"], r["branch_b"]) and x not in \
                    (r["branch_a"], r["branch_b"]):
                r["status"], r["lowest"] = "repeated", None
                r["note"] = "; ".join(filter(None, [r["note"], f"{y} is on {x}'s branch here"]))
