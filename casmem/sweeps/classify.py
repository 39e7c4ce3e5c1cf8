"""Classification of a sweep case (the paper's phase diagram, Fig. 5) and the Ves = 1 check.

From the physics: the continuation traces every step that fails or jumps (casmem.solvers.trace),
so a fold is a located turning point of the equilibrium curve, not a step heuristic.

- snapthrough: two traced folds with a bistable range, an open-branch fold (a maximum of the
  coat area: the open bud ends) and a closed-branch fold below it (the closed bud begins);
- closed: the neck stop rule fired with no fold on the way;
- open: neither, the scan reached its last value;
- failed: nothing converged, three steps in a row failed, the last value could not be
  reached, or the case raised.

A fold that could not be traced (the fallback: only bracketed by bisection) keeps the older
test, a jump that raises H(0) by at least SIGNIFICANT_JUMP |C0|, with a warning.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from ..solvers.outcomes import Stop, StopReason

# A fold counts as a snapthrough when H(0) rises across the jump by at least this
# fraction of C0. Measured: real snapthroughs jump by 0.3-0.6 C0; the fold test's
# false alarm in the last step of a fast neck closure (the neck radius goes like a
# square root of the remaining area, so the tip-height change does not halve under
# bisection) changes H(0) by ~1e-4 C0. 5% is also the continuation's own H(0) scale.
SIGNIFICANT_JUMP = 0.05
# Away from the transition band the classification must follow Ves = 1.
VES_BAND = (0.5, 2.0)
CLASSES = ("closed", "snapthrough", "open", "failed")
# a vesicle's case (geometry: vesicle) is no bud on a patch; its walk in v or c0:
# - continued: reached the scan's last value on one branch;
# - turned: a traced fold (scan.method: trace), the rows go on along the same branch through it;
# - jumped: a fold only bracketed, the rows after it lie on another branch;
# - budded: the neck stop fired (a neck below scan.stop_when.neck_radius_below);
# - ended: the branch could not be followed to the last value (it loses its stability there,
#   or ends): its converged rows are kept;
# - failed: nothing converged.
VESICLE_CLASSES = ("continued", "turned", "jumped", "budded", "ended", "failed")


def _num(v):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def significant(fold: dict, c0: float) -> bool:
    """Does this fold's jump raise H(0) by at least SIGNIFICANT_JUMP |C0| (a snapthrough)?"""
    if c0 == 0.0:
        return False
    jump = fold["tip_curvature_after_per_nm"] - fold["tip_curvature_before_per_nm"]
    return math.copysign(1.0, c0) * jump >= SIGNIFICANT_JUMP * abs(c0)


def bistable(folds: list[dict]):
    """(open fold, closed fold) of a traced snapthrough: a maximum of the coat area (the open
    branch ends) and a minimum below it (the closed branch begins), else None."""
    tmax = [f for f in folds if f.get("kind") == "traced" and f.get("turn") == "maximum"]
    tmin = [f for f in folds if f.get("kind") == "traced" and f.get("turn") == "minimum"]
    for fo in tmax:
        below = [f for f in tmin if f["value"] < fo["value"]]
        if below:
            return fo, max(below, key=lambda f: f["value"])
    return None


def _jump(f: dict):
    a, b = f.get("tip_curvature_after_per_nm"), f.get("tip_curvature_before_per_nm")
    return None if a is None or b is None else a - b


def summarize(rows: list[dict], converged: list[bool], folds: list[dict], stop: Optional[Stop], c0: float,
              barriers: Optional[list] = None, vesicle: bool = False) -> dict:
    """Classification and summary from a finished continuation (its summary rows, folds as
    dicts, its Stop (None: it ran to the end), the barriers of its traced bistable range);
    `vesicle`: a closed vesicle's case (VESICLE_CLASSES)."""
    stopped_by = "" if stop is None else stop.message
    ok = [r for r, c in zip(rows, converged) if c]
    pair = bistable(folds)
    folds = [dict(f, tip_curvature_jump_per_nm=_jump(f),
                  significant=(pair is not None) if f.get("kind") == "traced" else significant(f, c0))
             for f in folds]
    out = {"folds": folds, "stopped_by": stopped_by, "stop_reason": None if stop is None else stop.reason.value,
           "steps": len(rows), "converged_steps": len(ok),
           "failed_steps": len(rows) - len(ok), "status": "ok", "error": None,
           "warnings": _warnings(rows, ok, folds, pair), "bistable": None}
    if pair is not None:
        out["bistable"] = _bistable_summary(*pair, barriers)
    if ok:
        out["final"], out["tip_curvature_path"] = _final(ok[-1]), _tip_curvature_path(ok)
    cls, reason = (_classify_vesicle(rows, converged, ok, folds, stop) if vesicle else
                   _classify(rows, converged, ok, folds, stop, pair, out.get("final")))
    if cls == "failed":
        out["status"] = "failed"
        out["error"] = reason
    out["classification"], out["reason"] = cls, reason
    return out


def _bistable_summary(fo: dict, fc: dict, barriers: Optional[list]) -> dict:
    """The traced bistable range between the open fold fo and the closed fold fc, with the
    barriers across it."""
    bars = [b["barrier_total_kBT"] for b in (barriers or [])]
    return {
        "open_fold_coat_area_nm2": fo["value"], "closed_fold_coat_area_nm2": fc["value"],
        "range_nm2": fo["value"] - fc["value"],
        "open_fold_tip_curvature_per_nm": fo["tip_curvature_per_nm"],
        "closed_fold_tip_curvature_per_nm": fc["tip_curvature_per_nm"],
        "open_fold_energy_total_kBT": fo.get("energy_total_kBT"),
        "closed_fold_energy_total_kBT": fc.get("energy_total_kBT"),
        "landed_at_coat_area_nm2": fo.get("value_first_after_jump"),
        "landed_tip_curvature_per_nm": fo.get("tip_curvature_after_per_nm"),
        "barrier_total_max_kBT": max(bars) if bars else None,
        "barrier_total_min_kBT": min(bars) if bars else None,
        "barrier_range_nm2": [barriers[0]["value"], barriers[-1]["value"]] if barriers else None,
        "barriers": list(barriers or []),
    }


def _final(last: dict) -> dict:
    """The last converged row's shape."""
    return {"coat_area_nm2": _num(last["coat_area_nm2"]), "scan_value": _num(last["scan_value"]),
            "neck_radius_nm": _num(last["neck_radius_nm"]),
            "tip_curvature_per_nm": _num(last["tip_curvature_per_nm"]),
            "tip_height_nm": _num(last["tip_height_nm"]),
            "energy_total_kBT": _num(last["energy_total_kBT"])}


def _tip_curvature_path(ok: list[dict]) -> dict:
    """H(0) along the converged rows: its range and its largest change in one step."""
    h = np.array([_num(r["tip_curvature_per_nm"]) for r in ok], float)
    a = np.array([_num(r["coat_area_nm2"]) for r in ok], float)
    dh = np.abs(np.diff(h))
    big = int(np.argmax(dh)) if dh.size else None
    return {"first": h[0], "last": h[-1], "min": float(h.min()), "max": float(h.max()),
            "largest_step_change": None if big is None else float(dh[big]),
            "largest_step_at_coat_area_nm2": None if big is None else [a[big], a[big + 1]]}


def _warnings(rows: list[dict], ok: list[dict], folds: list[dict], pair) -> list[str]:
    """What a reader of the classification should know: untraced or unpartnered folds,
    unphysical solutions, ignored folds, failed steps."""
    warn = []
    untraced = [f for f in folds if f.get("kind") != "traced"]
    if untraced:
        warn.append(f"{len(untraced)} fold(s) not traced (only bracketed by bisection; classified by the "
                    f"H(0) jump test)")
    if any(f.get("kind") == "traced" for f in folds) and pair is None:
        warn.append("a traced fold without its partner: no bistable range found")
    negative = [r for r in ok if (_num(r["neck_radius_nm"]) or 0.0) < 0.0]
    if negative:
        warn.append(f"{len(negative)} solution(s) with a negative neck radius (the meridian crosses the "
                    f"axis: self-intersecting, unphysical), first at coat area "
                    f"{_num(negative[0]['coat_area_nm2']):.6g} nm^2")
    ignored = [f for f in folds if not f["significant"] and f.get("kind") != "traced"]
    if ignored:
        warn.append(f"{len(ignored)} fold(s) ignored: the H(0) jump is below {SIGNIFICANT_JUMP:g} |C0| "
                    f"(a fast neck closure, not a snapthrough)")
    if len(rows) > len(ok):
        warn.append(f"{len(rows) - len(ok)} failed step(s); the scan went on from the last good solution")
    return warn


def _classify(rows, converged, ok, folds, stop: Optional[Stop], pair, final: Optional[dict]):
    """(class, reason): failures first, then a traced snapthrough, an untraced one, a closed
    neck, else open."""
    stopped_by = "" if stop is None else stop.message
    closed = stop is not None and stop.reason is StopReason.NECK
    then = "; then the neck closed" if closed else "; the neck did not close"
    if not ok:
        return "failed", _nothing_converged(rows, stopped_by)
    if stop is not None and stop.reason is StopReason.FAILURES:
        return "failed", (f"{stopped_by}: {rows[-1]['message']}; try more scan.steps, "
                          "solver.max_halvings or solver.max_iter")
    if pair is not None:
        return "snapthrough", _traced_reason(*pair, closed, then)
    if any(f["significant"] for f in folds):
        f = next(f for f in folds if f["significant"])
        return "snapthrough", (f"fold between {f['value_last_on_branch']:.6g} and {f['value_first_after_jump']:.6g}: "
                               f"H(0) {f['tip_curvature_before_per_nm']:.4g} -> {f['tip_curvature_after_per_nm']:.4g}"
                               f" 1/nm" + then + " (not traced)")
    if closed:
        return "closed", stopped_by
    if converged[-1]:
        reason = "the scan reached its last value without a neck closure or a fold"
        neck = final["neck_radius_nm"]
        if neck is not None:
            reason += f" (an Omega bud, neck {neck:.3g} nm, not closed to the threshold)"
        return "open", reason
    return "failed", f"the scan's last value did not converge: {rows[-1]['message']}"


def _nothing_converged(rows, stopped_by: str) -> str:
    msg = rows[0]["message"] if rows else (stopped_by or "the first solve did not converge")
    return f"no step converged: {msg}"


def _classify_vesicle(rows, converged, ok, folds, stop: Optional[Stop]):
    """(class, reason) of a vesicle's case (VESICLE_CLASSES)."""
    stopped_by = "" if stop is None else stop.message
    if not ok:
        return "failed", _nothing_converged(rows, stopped_by)
    if stop is not None and stop.reason is StopReason.NECK:
        return "budded", stopped_by
    last = f"{len(ok)} of {len(rows)} rows converged"
    short = stop is not None and stop.reason in (StopReason.FAILURES, StopReason.STALLED, StopReason.MAX_POINTS)
    if short or not converged[-1]:
        bad = next((r["message"] for r, c in zip(reversed(rows), reversed(converged)) if not c), "")
        why = "; ".join(w for w in (stopped_by, bad) if w)
        return "ended", f"the branch could not be followed to the scan's last value ({last}): {why}"
    traced = [f for f in folds if f.get("kind") == "traced"]
    if traced:
        return "turned", (f"{len(traced)} traced fold(s), first at {_num(traced[0].get('value'))}; the rows follow the "
                          f"branch through it ({last})")
    if folds:
        f = folds[0]
        at = lambda k: "?" if _num(f.get(k)) is None else f"{_num(f.get(k)):.6g}"    # noqa: E731
        return "jumped", (f"a fold between {at('value_last_on_branch')} and {at('value_first_after_jump')}: "
                          f"the rows after it lie on another branch ({last})")
    return "continued", f"the scan reached its last value on one branch ({last})"


def _traced_reason(fo: dict, fc: dict, closed: bool, then: str) -> str:
    """The reason of a traced snapthrough: the bistable range, and whether the snap lands past
    the neck stop."""
    land = fo.get("value_first_after_jump")
    reason = (f"traced folds: the open branch ends at {fo['value']:.8g} (H(0) {fo['tip_curvature_per_nm']:.4g} "
              f"1/nm), the closed branch begins at {fc['value']:.8g} (H(0) {fc['tip_curvature_per_nm']:.4g} "
              f"1/nm): bistable over {fo['value'] - fc['value']:.6g}")
    if closed and land is not None and land < fo["value"]:
        return reason + (f"; the closed branch reaches the neck stop at {land:.6g}, inside the bistable range: "
                         f"the snap lands on a bud already past the stop")
    return reason + then


def ves_check(recs: list, band=VES_BAND) -> dict:
    """Closed/snapthrough where Ves > band[1], open where Ves < band[0]."""
    agree, disagree, inside = 0, [], 0
    for r in recs:
        v, cls = r["vesiculation_number"], r["classification"]
        if cls == "failed" or v is None:        # (None: a sweep.x grid, no Ves)
            continue
        if band[0] <= v <= band[1]:
            inside += 1
            continue
        want = ("closed", "snapthrough") if v > band[1] else ("open",)
        if cls in want:
            agree += 1
        else:
            disagree.append({"case": r["case"], "ves": v, "classification": cls})
    return {"band": list(band), "outside_band_agree": agree, "outside_band_disagree": disagree,
            "inside_band": inside,
            "inside_band_classes": counts([r for r in recs if r["vesiculation_number"] is not None
                                           and band[0] <= r["vesiculation_number"] <= band[1]])}


def counts(recs) -> dict:
    """{class: number of cases}: the patch's CLASSES, or a vesicle sweep's VESICLE_CLASSES."""
    seen = {r["classification"] for r in recs}
    classes = VESICLE_CLASSES if seen - set(CLASSES) else CLASSES
    return {c: sum(r["classification"] == c for r in recs) for c in classes}


