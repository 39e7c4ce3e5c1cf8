"""The cusp table: the fold curve and its cusp for C0 = 0.01 ... 0.05 1/nm on the phase diagram's
scaled scenes (configs/phase-diagram.yaml, as the sweep builds them), at two meshes (mesh
convergence), each checked against the shape-equation fold locator (two points per fold branch
and the open boundary, casmem.verify.bvp_fold.check_fold_curve).

    PYTHONPATH=. nice python3 scripts/cusp_table.py RESULTS_DIR [--c0 0.01 0.02 ...]
        [--intervals 120 240] [--no-bvp] [--config configs/phase-diagram.yaml]

Writes RESULTS_DIR/cusp_<C0>_<N>.json (the curve, its checks, times) and RESULTS_DIR/cusp_table.md.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from casmem.io.provenance import json_default
from casmem.model import config as cfgmod
from casmem.model.scene import Scene
from casmem.solvers.foldcurve import fold_curve
from casmem.sweeps.cusps import START_VES
from casmem.sweeps.plan import case_config
from casmem.verify.bvp_fold import check_fold_curve


def run_one(cfg, c0, n, bvp, out: Path) -> dict:
    k = cfg["membrane"]["bending_rigidity"]
    lam = k * (c0 / (2 * START_VES)) ** 2            # inside the bistable band (docs/foldcurve.md)
    sc = Scene(case_config(cfg, lam, c0, {"mesh.intervals": n}))
    t0 = time.perf_counter()
    fc = fold_curve(sc)
    rec = fc.as_dict()
    rec["curve_seconds"] = time.perf_counter() - t0
    if bvp and fc.cusp is not None:
        rec["bvp_checks"] = check_fold_curve(fc, boundary=True)
    (out / f"cusp_{c0:g}_{n}.json").write_text(json.dumps(rec, indent=1, default=json_default))
    c = fc.cusp
    print(f"C0 {c0:g}, {n} intervals: {fc.status} in {rec['curve_seconds']:.1f} s ({fc.solves} solves)"
          + (f": cusp lambda0 {c.tension_pN_per_nm:.10g} pN/nm, Ves {c.vesiculation_number:.7f}" if c else "")
          + "".join(f"; {r['side']} {r.get('rel', r.get('error'))}" for r in rec.get("bvp_checks", [])), flush=True)
    return rec


def fmt(v, spec):
    return "" if v is None else format(v, spec)


def table(recs: list) -> str:
    lines = ["| C0 (1/nm) | N | lambda0 cusp (pN/nm) | Ves cusp | coat area (nm^2) | A C0^2 | H(0) (1/nm) "
             "| open boundary lambda0 (pN/nm) | Ves | status | seconds |", "|" + "---|" * 11]
    for r in recs:
        c = r["cusp"] or {}
        a = c.get("coat_area_nm2")
        lines.append(f"| {r['spontaneous_curvature_per_nm']:g} | {r['intervals']} | {fmt(c.get('tension_pN_per_nm'), '.10g')} "
                     f"| {fmt(c.get('vesiculation_number'), '.7f')} | {fmt(a, ',.4f')} "
                     f"| {fmt(None if a is None else a * r['spontaneous_curvature_per_nm'] ** 2, '.4f')} "
                     f"| {fmt(c.get('tip_curvature_per_nm'), '.6f')} | {fmt(r['open_boundary_tension_pN_per_nm'], '.9g')} "
                     f"| {fmt(r['open_boundary_vesiculation_number'], '.6f')} | {r['status']} | {r['curve_seconds']:.1f} |")
    return "\n".join(lines)


def convergence(recs: list) -> str:
    by = {}
    for r in recs:
        by.setdefault(r["spontaneous_curvature_per_nm"], []).append(r)
    lines = ["| C0 (1/nm) | meshes | lambda0 cusp | Ves cusp | cusp area | open boundary lambda0 |", "|" + "---|" * 6]
    for c0, rs in sorted(by.items()):
        rs = sorted(rs, key=lambda r: r["intervals"])
        for a, b in zip(rs[:-1], rs[1:]):
            if not (a["cusp"] and b["cusp"]):
                continue

            def rel(f):
                x, y = f(a), f(b)
                return "" if x is None or y is None else f"{y / x - 1:.1e}"
            lines.append(f"| {c0:g} | {a['intervals']} -> {b['intervals']} "
                         f"| {rel(lambda r: r['cusp']['tension_pN_per_nm'])} | {rel(lambda r: r['cusp']['vesiculation_number'])} "
                         f"| {rel(lambda r: r['cusp']['coat_area_nm2'])} | {rel(lambda r: r['open_boundary_tension_pN_per_nm'])} |")
    return "\n".join(lines)


def bvp_table(recs: list) -> str:
    lines = ["| C0 (1/nm) | N | closed-fold side (rel. area) | open-fold side (rel. area) | open boundary (rel. area) "
             "| worst | BVP seconds |", "|" + "---|" * 7]
    for r in recs:
        ch = r.get("bvp_checks")
        if not ch:
            continue

        def cell(side):
            return ", ".join(f"{x['rel']:.1e} (lambda0 {x['tension_pN_per_nm']:.4g})" if "rel" in x else "failed: " + x["error"][:60]
                             for x in ch if x["side"] == side)
        worst = max((abs(x["rel"]) for x in ch if "rel" in x), default=None)
        lines.append(f"| {r['spontaneous_curvature_per_nm']:g} | {r['intervals']} | {cell('closed')} | {cell('open')} "
                     f"| {cell('open boundary')} | {fmt(worst, '.1e')} | {sum(x['seconds'] for x in ch):.0f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--c0", type=float, nargs="+", default=[0.01, 0.02, 0.03, 0.04, 0.05])
    ap.add_argument("--intervals", type=int, nargs="+", default=[120, 240])
    ap.add_argument("--no-bvp", action="store_true", help="skip the shape-equation checks")
    ap.add_argument("--config", default="configs/phase-diagram.yaml")
    a = ap.parse_args(argv)
    a.results.mkdir(parents=True, exist_ok=True)
    cfg = cfgmod.load(a.config)
    t0 = time.perf_counter()
    recs = [run_one(cfg, c0, n, not a.no_bvp, a.results) for c0 in a.c0 for n in a.intervals]
    md = [f"# Cusp table ({a.config}, seeded at Ves {START_VES:g})", "",
          f"`PYTHONPATH=. python3 scripts/cusp_table.py {' '.join(sys.argv[1:])}` ({time.perf_counter() - t0:.0f} s)", "",
          table(recs), "", "Mesh convergence (relative change):", "", convergence(recs)]
    if not a.no_bvp:
        md += ["", "Fold points against the shape-equation fold locator (casmem.verify.bvp_fold.fold_near, "
               "tol 1e-9): NLP coat area / BVP coat area - 1:", "", bvp_table(recs)]
    (a.results / "cusp_table.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0 if all(r["status"] == "ok" for r in recs) else 1


if __name__ == "__main__":
    sys.exit(main())
