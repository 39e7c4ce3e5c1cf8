"""The spontaneous-curvature model's vesicles (Seifert, Berndl & Lipowsky, Phys. Rev. A 44, 1182
(1991), "SBL"): energy branches, transition and limit lines in the (v, c0) plane, beside the
published numbers (docs/vesicles.md).

    nice python3 scripts/vesicle_phase_diagram.py [--out DIR] [--workers N] [--quick]

1. c0 = 0: the prolate, oblate and stomatocyte branches (configs/vesicle-prolate.yaml, -oblate,
   -stomatocyte: continuation in v) and where their energies e = E / (8 pi kappa) cross.
2. Pears at c0 = 2.4 (SBL Fig. 11) and 3 (Fig. 13): the pear branch traced through its fold
   (configs/vesicle-pear-trace.yaml, the vesicle's area difference held), prolate-1 from v = 0.99,
   and the landmarks: M^pear (the fold), C1^pear (where prolate-1 loses its stability to the pear,
   located by scripts/vesicle_sbl_lines.py; the traced pear's own meeting with prolate-1, equal pole
   curvatures, as "C1^pear (traced)"), D^pear (pear and prolate-1 of equal energy; at c0 = 3.3 from
   a pear continued to narrower necks, NARROW_PEARS), the prolate-1 maximum.
3. The (v, c0) plane: `casmem sweep` of configs/vesicle-phase-diagram.yaml (sweep.x over c0) for
   the prolate, oblate and stomatocyte branches (its sweep.branches: one sweep, OUT/sweeps/branches); at each c0 the crossings (transition lines
   D^{pro/obl}, D^{sto}); the pear branch at each c0 of PEARS (its start v in the stable range)
   continued up (its fold M^pear, traced) and down to a 2 nm neck, with prolate-1 (D^pear); D^sto
   and the oblate's loss of stability from scripts/vesicle_sbl_lines.py (the stomatocyte carried
   in c0 from the c0 = 0 one; the sweep's own D^sto, from nested spheres, is reported as a check);
   the limit lines L^pear and L^sto of the two-sphere limit shapes (casmem.verify.closed_forms).
   M^pear is drawn as a line: the c0 = 2.4 pear's fold continued in c0 up to the largest c0 of
   PEARS (casmem.fold_curve, scripts/vesicle_fold_line.py; OUT/mpear_line.json); M^pro likewise:
   prolate-1's fold held up-down symmetric (configs/vesicle-prolate-symmetric.yaml) continued in
   c0 from 2.4 down to 2.1 and up to 3.3 (OUT/mpro_line.json).

Crossings are the roots of the difference of the two branches' energies, each a cubic spline
through its rows (steps of 0.01 in v; the spline's error is ~1e-7 in e), on the part of each run
before its first jump (a run that jumps lands on another branch): casmem.sweeps.vesicle_lines,
which `casmem sweep` uses for a config's sweep.branches. Writes OUT/branches_c0_0.png,
OUT/pears.png, OUT/phase_diagram.png, OUT/shapes.png, OUT/points.csv, OUT/report.md and
OUT/lines.json (vesicle_sbl_lines); the runs in OUT/runs/ and OUT/lines.json are reused when they
exist.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import casmem  # noqa: E402
from casmem.sweeps.vesicle_lines import crossings, first_branch, num  # noqa: E402,F401  (one place for the crossings)
from casmem.verify import closed_forms as cf  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import vesicle_sbl_lines  # noqa: E402  (C1^pear located, D^sto continued in c0)

CONFIGS = ROOT / "configs"
R0 = 100.0                      # nm, the configs' vesicle.area = 4 pi R0^2
C_OF = lambda c0: c0 / (2.0 * R0)    # membrane.spontaneous_curvature (1/nm) of SBL's c0 = 2 C R0
# the pear branch at these c0: (the v it starts from, inside its stable range)
PEARS = {2.4: 0.75, 2.7: 0.80, 3.0: 0.86, 3.3: 0.90}
# the trace's mesh where the config's 160 intervals land on prolate-1 from the pear start (c0 = 2.7,
# v = 0.80: a waist of 57 nm, no neck; on the budding run's 200 intervals the same start is the pear)
TRACE_INTERVALS = {2.7: 200}
# pears continued to narrower necks where D^pear lies below the 2 nm stop (c0 = 3.3: the pear is
# still above prolate-1 there): {c0: (intervals, neck stop nm)}
NARROW_PEARS = {3.3: (300, 0.6)}
# the points of SBL's figures as docs/vesicles.md has them (figure, label, v, e)
PUBLISHED = [
    (0.0, "prolate/oblate (quoted)", 0.65, None), (0.0, "oblate/stomatocyte (quoted)", 0.59, None),
    (2.4, "prolate-1 maximum", 0.822, 0.124), (2.4, "D^pear", 0.749, 0.108), (2.4, "C1^pear", 0.718, 0.086),
    (2.4, "M^pro", 0.705, 0.068), (2.4, "prolate-2 minimum", 0.700, 0.037), (2.4, "C^pear", 0.705, 0.041),
    (2.4, "M^pear", 0.800, 0.200),
    (3.0, "prolate-1 maximum", 0.890, 0.287), (3.0, "D^pear", 0.823, 0.270), (3.0, "C1^pear", 0.750, 0.210),
    (3.0, "prolate-1 end", 0.707, 0.100), (3.0, "M^pear", 0.890, 0.450),
]

# the PUBLISHED points that lie on a line of the (v, c0) diagram: {line: [(c0, v)]}
PUBLISHED_LINES = {"D^pro/obl": [(0.0, 0.65)], "D^obl/sto": [(0.0, 0.59)], "D^pear": [(2.4, 0.749), (3.0, 0.823)],
                   "M^pear": [(2.4, 0.800), (3.0, 0.890)], "C1^pear": [(2.4, 0.718), (3.0, 0.750)],
                   "M^pro": [(2.4, 0.705), (3.0, 0.707)]}
# casmem's name of each PUBLISHED landmark (those not listed have none: M^pro, prolate-1's fold,
# lies on its unstable part, which the saddle test refuses; prolate-2 and C^pear are not traced)
OURS_OF = {"prolate/oblate (quoted)": "prolate/oblate", "oblate/stomatocyte (quoted)": "oblate/stomatocyte",
           "prolate-1 maximum": "prolate-1 max", "D^pear": "D^pear", "C1^pear": "C1^pear", "M^pear": "M^pear"}
# landmarks in points.csv but not drawn on the pears' figure (each on top of C1^pear, located)
OFF_FIGURE = ("C1^pear (traced)", "prolate-1 last stable")
# landmarks whose second number is not e: {label: what it is}
NOT_A_POINT = {"pear asymmetry reached": "|h1/h2 - 1|", "D^pear (neck below 2 nm)": "the pear's neck (nm), nearest row"}


# ============================================================================ runs
def _run(job):
    """One casmem.scan into its folder (reused if it finished): (name, rows, folds)."""
    name, config, over, out = job
    d = Path(out) / "runs" / name
    try:
        res = casmem.scan(str(config), set=over, out=d, resume=d.exists())
    except Exception as exc:            # a failed run is data
        return name, [], [], f"{type(exc).__name__}: {exc}"
    return name, list(res.rows), [f.as_dict() for f in res.folds], res.status


def runs(jobs, out, workers):
    """{name: (rows, folds, status)} of the jobs [(name, config, set)], `workers` at a time."""
    todo = [(n, c, s, str(out)) for n, c, s in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return {n: (r, f, st) for n, r, f, st in pool.map(_run, todo)}


def sweep(out, workers, quick, extra=None):
    """The c0 grid of configs/vesicle-phase-diagram.yaml, its branches (prolate, oblate,
    stomatocyte: sweep.branches) in one casmem.sweep: ({branch: {c0: rows}}, its transition lines)."""
    over = {"sweep.workers": workers}
    if quick:
        over.update({"sweep.x.steps": 3, "mesh.intervals": 100})
    over.update(extra or {})
    d = Path(out) / "sweeps" / "branches"
    res = casmem.sweep(str(CONFIGS / "vesicle-phase-diagram.yaml"), set=over, out=d, plots=False,
                       log=lambda s: print("  " + s, flush=True))
    table = {}
    for rec in res.records:
        c = rec["axes"]["membrane.spontaneous_curvature"] * 2 * R0
        p = d / rec["run_dir"] / "summary.csv"
        table.setdefault(rec["branch"], {})[round(c, 6)] = list(csv.DictReader(open(p))) if p.exists() else []
    return table, list(res.lines)


def mpear_line(out, quick):
    """M^pear as a fold line (scripts/vesicle_fold_line.py, OUT/mpear_line.json, reused): from the
    pear trace at c0 = 2.4 to the largest c0 of PEARS; [(c0, v)] of its points."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import vesicle_fold_line
    d = vesicle_fold_line.compute(out, seed_c0=min(PEARS), stop_c0=max(PEARS), intervals=quick.get("mesh.intervals"),
                                  log=lambda s: print("  " + s, flush=True))
    print(f"  M^pear line: {d['status']}, {len(d['points'])} points, {d['seconds']:.0f} s", flush=True)
    return [(p["c0"], p["v"]) for p in d["points"]]


MPRO_ENDS = (2.1, 3.3)     # the M^pro line drawn: from the c0 = 2.4 seed down to 2.1 (below it turns) and up


def mpro_line(out, quick):
    """M^pro as a fold line (casmem.fold_curve on configs/vesicle-prolate-symmetric.yaml, prolate-1
    held up-down symmetric, seeded at c0 = 2.4; OUT/mpro_line.json, reused): down to MPRO_ENDS[0]
    and up to MPRO_ENDS[1]; [(c0, v)] of its points."""
    path = out / "mpro_line.json"
    if path.exists():
        return [tuple(q) for q in json.loads(path.read_text())["points"]]
    cfg, pts, t0 = str(CONFIGS / "vesicle-prolate-symmetric.yaml"), set(), time.perf_counter()
    status = []
    for c0 in MPRO_ENDS:
        c = casmem.fold_curve(cfg, set=dict(quick), parameter="membrane.spontaneous_curvature", stop=C_OF(c0))
        status.append(c.status)
        pts.update((p.reduced_spontaneous_curvature, p.reduced_volume) for p in c.points)
    d = {"status": status, "points": sorted(pts), "seconds": time.perf_counter() - t0}
    path.write_text(json.dumps(d, indent=1))
    print(f"  M^pro line: {status}, {len(pts)} points, {d['seconds']:.0f} s", flush=True)
    return d["points"]


# ============================================================================ analysis
def maximum(b):
    """(v, e) of the largest e of a branch, refined by the parabola through its neighbours."""
    i = int(np.argmax(b["e"]))
    if 0 < i < len(b["v"]) - 1:
        c = np.polyfit(b["v"][i - 1:i + 2], b["e"][i - 1:i + 2], 2)
        v = -c[1] / (2 * c[0])
        return v, float(np.polyval(c, v))
    return b["v"][i], b["e"][i]


def pear_branch(rows_dn, rows_up):
    """(the stable pear branch, the unstable one) from a continuation down in v (to the neck
    stop) and a trace up (held area difference: the stable pear to its fold, then the unstable
    pear back down; the free continuation after it is prolate-1, left out)."""
    down = []
    for r in rows_dn:
        if r.get("status") != "ok" or "jump" in (r.get("flag") or ""):
            break
        down.append(r)
    held = [r for r in rows_up if (r.get("flag") or "").startswith("held: reduced area difference")
            and r.get("status") == "ok"]
    stable = first_branch(down + [r for r in held if r.get("branch") == "stable"])
    unstable = first_branch([dict(r, flag="") for r in held if r.get("branch") == "unstable"])
    return stable, unstable


def traced_landmarks(rows, folds, prolate1=None):
    """M^pear (the traced fold, a maximum of v) and C1^pear of a pear trace. C1^pear is where the
    unstable pear becomes up-down symmetric, i.e. meets prolate-1 (a pitchfork): the asymmetry
    (h1 - h2)^2 of the pole curvatures is linear in v there, so C1^pear is the root of the line
    through the unstable branch's last two points, provided they are already within 5 % of
    symmetric (its e is prolate-1's there). Also returns the smallest relative asymmetry reached."""
    out = {}
    for f in folds:
        if f.get("kind") == "traced" and f.get("turn") == "maximum":
            e = f["energy_total_kBT"] * 4.114 / (4 * math.pi * 320.0)
            out["M^pear"] = (f["value"], e)
    un = [(num(r, "reduced_volume"), *map(float, r["pole_curvatures_per_nm"].split()))
          for r in rows if r.get("status") == "ok" and r.get("branch") == "unstable"
          and (r.get("flag") or "").startswith("held: reduced area difference")
          and len((r.get("pole_curvatures_per_nm") or "").split()) == 2]
    if len(un) >= 2:
        (v1, a1, b1), (v2, a2, b2) = un[-2], un[-1]
        asym = abs(a2 / b2 - 1)
        out["pear asymmetry reached"] = (v2, asym)
        q1, q2 = (a1 - b1) ** 2, (a2 - b2) ** 2
        if asym < 0.05 and q1 > q2 and v1 != v2:
            vc = v2 - q2 * (v1 - v2) / (q1 - q2)
            e = math.nan
            if prolate1 is not None and prolate1["v"][0] - 0.01 <= vc <= prolate1["v"][-1]:   # <= 0.01 beyond its last point
                from scipy.interpolate import CubicSpline
                e = float(CubicSpline(prolate1["v"], prolate1["e"])(vc))
            out["C1^pear (traced)"] = (vc, e)
    return out


# ============================================================================ figures
def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def branches_figure(out, c0_0, points):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4), layout="constrained")
    for name, col in (("prolate", "tab:blue"), ("oblate", "tab:green"), ("stomatocyte", "tab:red")):
        b = c0_0.get(name)
        if b is not None:
            ax.plot(b["v"], b["e"], "-", color=col, label=name)
    for lab, (v, e) in points.items():
        ax.plot(v, e, "ko", ms=4)
        ax.annotate(lab, (v, e), textcoords="offset points", xytext=(6, -12) if "fold" in lab else (4, 6), fontsize=7)
    for c, lab, v, e in PUBLISHED:
        if c == 0.0:
            ax.axvline(v, color="0.6", ls=":", lw=1)
            ax.text(v, 1.02, f" SBL {lab}", rotation=90, fontsize=6, va="bottom", color="0.4")
    ax.plot(1.0, 1.0, "kD", ms=5, label="sphere, e = 1")
    ax.set_xlabel("reduced volume v")
    ax.set_ylabel(r"$e = E / 8\pi\kappa$")
    ax.set_title("c0 = 0: casmem's branches (dotted: SBL's quoted transitions)", fontsize=9)
    ax.legend(fontsize=7)
    return fig.savefig(out / "branches_c0_0.png", dpi=130) or out / "branches_c0_0.png"


def pears_figure(out, pears, marks):
    plt = pyplot()
    cs = sorted(pears)
    fig, axes = plt.subplots(1, len(cs), figsize=(5.2 * len(cs), 4.2), squeeze=False, layout="constrained")
    for ax, c0 in zip(axes[0], cs):
        for name, col, ls in (("prolate-1", "tab:blue", "-"), ("pear", "tab:red", "-"),
                              ("pear (unstable)", "tab:red", "--")):
            b = pears[c0].get(name)
            if b is not None:
                ax.plot(b["v"], b["e"], ls, color=col, label=name)
        for lab, (v, e) in marks.get(c0, {}).items():
            if lab in NOT_A_POINT or lab in OFF_FIGURE or not math.isfinite(e):
                continue
            ax.plot(v, e, "ko", ms=4)
            ax.annotate(lab, (v, e), textcoords="offset points", xytext=(4, 4), fontsize=7)
        pub = [(v, e, lab) for c, lab, v, e in PUBLISHED if c == c0 and e is not None]
        if pub:
            ax.plot([p[0] for p in pub], [p[1] for p in pub], "D", mfc="none", color="0.45", ms=6,
                    label="SBL (read off the figure)")
        ax.plot(1.0, cf.sphere_reduced_energy(c0), "kD", ms=5)
        if c0 > cf.SYMMETRIC_LIMIT_C0:
            L = cf.limit_shape_from_c0(c0)
            ax.plot(L.v, L.e, "k*", ms=8, label="limit shape (closed form)")
        ax.set_xlabel("reduced volume v")
        ax.set_ylabel(r"$e = E / 8\pi\kappa$")
        ax.set_title(f"c0 = {c0:g} (dashed: unstable)", fontsize=9)
        ax.legend(fontsize=7)
    fig.savefig(out / "pears.png", dpi=130)
    return out / "pears.png"


def diagram_figure(out, lines, closures):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.8, 5.6), layout="constrained")
    v = np.linspace(cf.SYMMETRIC_LIMIT_V, 0.985, 200)
    ax.plot(v, cf.limit_line(v, "pear"), "k-", lw=1.5, label=r"$L^{pear}$ (limit shapes, closed form)")
    vs = np.linspace(0.3, 0.985, 200)
    ax.plot(vs, cf.limit_line(vs, "stomatocyte"), "k--", lw=1.5, label=r"$L^{sto}$ (closed form)")
    styles = {"D^pro/obl": ("tab:green", "o"), "D^obl/sto": ("tab:red", "s"), "D^pear": ("tab:purple", "^"),
              "M^pear": ("tab:orange", "v"), "C1^pear": ("tab:brown", "D"), "oblate unstable": ("tab:pink", "s"),
              "M^pro": ("tab:cyan", "<")}
    tex = {"D^pro/obl": r"$D^{pro/obl}$", "D^obl/sto": r"$D^{sto}$", "D^pear": r"$D^{pear}$",
           "M^pear": r"$M^{pear}$", "C1^pear": r"$C_1^{pear}$ (located)",
           "oblate unstable": "oblate unstable (to the stomatocyte)", "M^pro": r"$M^{pro}$ (held symmetric)"}
    for name, pts in lines.items():
        c, m = styles.get(name, ("0.3", "."))
        if pts:
            p = sorted(pts)
            ax.plot([q[1] for q in p], [q[0] for q in p], (":" if name == "oblate unstable" else "-") + m, color=c,
                    ms=5, label=f"{tex.get(name, name)} (casmem)")
        pub = PUBLISHED_LINES.get(name, [])
        if pub:
            ax.plot([q[1] for q in pub], [q[0] for q in pub], m, mfc="none", mew=1.3, color=c, ms=10)
    ax.plot([], [], "o", mfc="none", color="0.3", ms=10, label="SBL 1991 (open: its figures, as read)")
    if closures:
        ax.plot([q[1] for q in closures], [q[0] for q in closures], "x", color="k", ms=6,
                label="pear neck at 2 nm = 0.02 R0 (casmem)")
    ax.set_xlim(0.3, 1.0)   # D^sto reaches v = 0.37 at c0 = 1
    ax.set_ylim(-2.5, 5.0)
    ax.set_xlabel("reduced volume v")
    ax.set_ylabel(r"reduced spontaneous curvature $c_0 = 2 C R_0$")
    ax.set_title("spontaneous-curvature model: transition and limit lines", fontsize=9)
    ax.legend(fontsize=6.5, loc="upper left")
    fig.savefig(out / "phase_diagram.png", dpi=130)
    return out / "phase_diagram.png"


def shapes_figure(out, picks):
    """Meridians of each branch (mirrored), the neck where there is one."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(picks), figsize=(2.2 * len(picks), 3.6), squeeze=False, layout="constrained")
    for ax, (title, run_dir, step) in zip(axes[0], picks):
        try:
            with np.load(Path(run_dir) / "profiles.npz") as z:
                i = list(z["step"]).index(step)
                r, zz = z["r_nm"][i], z["z_nm"][i]
        except (OSError, ValueError, KeyError):
            ax.set_axis_off()
            continue
        ax.plot(r, zz, color="#d9a400")
        ax.plot(-r, zz, color="#d9a400")
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=7)
        ax.tick_params(labelsize=6)
    fig.savefig(out / "shapes.png", dpi=130)
    return out / "shapes.png"


# ============================================================================ main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "vesicle-phase-diagram"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="coarser meshes and grids")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    quick = {"mesh.intervals": 100} if a.quick else {}
    jobs = [("c0_0_prolate", CONFIGS / "vesicle-prolate.yaml", dict(quick)),
            ("c0_0_oblate", CONFIGS / "vesicle-oblate.yaml", dict(quick)),
            ("c0_0_stomatocyte", CONFIGS / "vesicle-stomatocyte.yaml", dict(quick))]
    for c0, v0 in PEARS.items():
        C = C_OF(c0)
        base = {"membrane.spontaneous_curvature": C, "solver.error_every": 0, **quick}
        jobs.append((f"c0_{c0:g}_prolate1", CONFIGS / "vesicle-prolate.yaml",
                     dict(base, **{"scan.stop": 0.68, "scan.steps": 32})))
        jobs.append((f"c0_{c0:g}_pear_up", CONFIGS / "vesicle-pear-trace.yaml",
                     dict(base, **{"vesicle.reduced_volume": v0, "scan.start": v0, "scan.stop": 0.97,
                                   "scan.steps": int(round((0.97 - v0) / 0.005)) + 1},
                          **({"mesh.intervals": TRACE_INTERVALS[c0]} if c0 in TRACE_INTERVALS else {}))))
        if c0 in NARROW_PEARS:
            n, stop = NARROW_PEARS[c0]
            jobs.append((f"c0_{c0:g}_pear_narrow", CONFIGS / "vesicle-pear-budding.yaml",
                         dict(base, **{"vesicle.reduced_volume": v0, "scan.start": v0, "scan.stop": v0 - 0.1,
                                       "scan.steps": 41, "scan.stop_when.neck_radius_below": stop,
                                       "mesh.intervals": n})))
        jobs.append((f"c0_{c0:g}_pear_down", CONFIGS / "vesicle-pear-budding.yaml",
                     dict(base, **{"vesicle.reduced_volume": v0, "scan.start": v0, "scan.stop": 0.70,
                                   "scan.steps": int(round((v0 - 0.70) / 0.0025)) + 1,
                                   "scan.stop_when.neck_radius_below": 2.0, "mesh.intervals": 200})))
    print(f"{len(jobs)} runs with {a.workers} workers ...", flush=True)
    R = runs(jobs, out, a.workers)
    for n, (rows, folds, st) in R.items():
        print(f"  {n}: {len(rows)} rows, {len(folds)} folds, {st}", flush=True)

    # 1. c0 = 0
    c0_0 = {k: first_branch(R[f"c0_0_{k}"][0]) for k in ("prolate", "oblate", "stomatocyte")}
    pts0 = {}
    for lab, (a_, b_) in (("prolate/oblate", ("prolate", "oblate")), ("oblate/stomatocyte", ("oblate", "stomatocyte"))):
        xs = crossings(c0_0[a_], c0_0[b_])
        if xs:
            pts0[lab] = xs[-1] if lab == "prolate/oblate" else xs[0]
    for f in R["c0_0_stomatocyte"][1]:
        if f.get("turn") == "maximum":
            pts0["stomatocyte fold"] = (f["value"], f["energy_total_kBT"] * 4.114 / (4 * math.pi * 320.0))
    made = [branches_figure(out, c0_0, pts0)]

    # 2. pears
    pears, marks, lines = {}, {}, {"D^pro/obl": [], "D^obl/sto": [], "D^pear": [], "M^pear": [], "C1^pear": [],
                                   "oblate unstable": []}
    closures = []
    # C1^pear located on prolate-1 and D^sto of the stomatocyte continued in c0 (vesicle_sbl_lines),
    # each on its finest mesh
    X = vesicle_sbl_lines.compute(out, log=lambda t: print("  " + t[:160], flush=True))
    finest = lambda name: {x["c0"]: x for x in sorted(X.get(name, []), key=lambda x: x["intervals"])}
    for c0 in PEARS:
        rows_up, folds_up, _ = R[f"c0_{c0:g}_pear_up"]
        rows_dn, _, _ = R[f"c0_{c0:g}_pear_down"]
        p1 = first_branch(R[f"c0_{c0:g}_prolate1"][0])
        stable, unstable = pear_branch(rows_dn, rows_up)
        pears[c0] = {"prolate-1": p1, "pear": stable, "pear (unstable)": unstable}
        m = traced_landmarks(rows_up, folds_up, p1)
        if p1 is not None:
            # prolate-1 continued down in v until it is a saddle (sign det KKT) or ends: its last
            # stable point and the first v that failed or jumped
            m["prolate-1 last stable"] = (p1["v"][0], p1["e"][0])
        xs = crossings(stable, p1)
        if not xs and c0 in NARROW_PEARS:
            # below the 2 nm stop: the narrow-neck run's rows that carry no flag (the first row
            # whose neck jumps is flagged unresolved)
            narrow = first_branch([r for r in R[f"c0_{c0:g}_pear_narrow"][0]
                                   if r.get("status") == "ok" and not r.get("flag")])
            xs = crossings(narrow, p1)
            if xs:
                m["D^pear (neck below 2 nm)"] = (xs[0][0], narrow["neck"][np.argmin(abs(narrow["v"] - xs[0][0]))])
        if xs:
            m["D^pear"] = xs[0]
            lines["D^pear"].append((c0, xs[0][0]))
        if p1 is not None:
            m["prolate-1 max"] = maximum(p1)
        if "M^pear" in m:
            lines["M^pear"].append((c0, m["M^pear"][0]))
        c1 = finest("C1^pear").get(c0)
        if c1 is not None:
            m["C1^pear"] = (c1["v"], c1["e"])
            lines["C1^pear"].append((c0, c1["v"]))
        marks[c0] = m
        stop = [r for r in rows_dn if "stop" in (r.get("flag") or "")]
        if stop:
            closures.append((c0, num(stop[-1], "reduced_volume")))
    made.append(pears_figure(out, {c: pears[c] for c in (2.4, 3.0) if c in pears}, marks))
    # the diagram draws M^pear as the fold line (the landmarks keep each trace's own fold)
    line = mpear_line(out, quick)
    if len(line) > 1:
        lines["M^pear"] = line
    line = mpro_line(out, quick)
    if len(line) > 1:
        lines["M^pro"] = line

    # 3. the (v, c0) plane: sweeps of the three branches
    print("sweeps ...", flush=True)
    S, _ = sweep(out, a.workers, a.quick)
    sweep_sto = []      # D^sto from the sweep's stomatocytes (nested spheres at v = 0.56), a check
    for c0 in sorted(S["prolate"]):
        pro, obl = first_branch(S["prolate"][c0]), first_branch(S["oblate"].get(c0, []))
        # a stomatocyte has a neck: at c0 > 0 the nested-spheres start relaxes to the discocyte
        # (the oblate branch itself, no neck), whose "crossing" with the oblate is no transition
        sto = first_branch([r for r in S["stomatocyte"].get(c0, []) if math.isfinite(num(r, "neck_radius_nm"))])
        xs = crossings(pro, obl)
        if xs:
            lines["D^pro/obl"].append((c0, xs[-1][0]))
        xs = crossings(obl, sto)
        if xs:
            sweep_sto.append((c0, xs[0][0]))
    for c0, x in finest("D^sto").items():
        if "v" in x:
            lines["D^obl/sto"].append((c0, x["v"]))
        if "oblate unstable v" in x:
            lines["oblate unstable"].append((c0, x["oblate unstable v"]))
    made.append(diagram_figure(out, lines, closures))
    picks = [("prolate, c0 = 0, v = 0.7", out / "runs" / "c0_0_prolate", 29),
             ("oblate, c0 = 0, v = 0.6", out / "runs" / "c0_0_oblate", 39),
             ("stomatocyte, c0 = 0, v = 0.6", out / "runs" / "c0_0_stomatocyte", 20)]
    for c0 in (2.4, 3.0):
        rows_dn = R.get(f"c0_{c0:g}_pear_down", ([], [], ""))[0]
        if rows_dn:
            picks.append((f"pear, c0 = {c0:g}, v = {num(rows_dn[0], 'reduced_volume'):.3g}",
                          out / "runs" / f"c0_{c0:g}_pear_down", int(rows_dn[0]["step"])))
    made.append(shapes_figure(out, picks))

    # the table
    with open(out / "points.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["c0", "what", "v", "e"])
        for lab, (v, e) in pts0.items():
            w.writerow([0.0, lab, repr(v), repr(e)])
        for c0, m in marks.items():
            for lab, (v, e) in m.items():
                w.writerow([c0, lab + (f" (column e: {NOT_A_POINT[lab]})" if lab in NOT_A_POINT else ""),
                            repr(float(v)), repr(float(e))])
        for name, pts in lines.items():
            if name in ("D^pear", "M^pear", "C1^pear"):
                continue
            for c0, v in pts:
                w.writerow([c0, name, repr(v), ""])
        for c0, v in closures:
            w.writerow([c0, "pear neck 2 nm", repr(v), ""])
    lines_md = [f"# SBL 1991 with casmem ({time.perf_counter() - t0:.0f} s)", "",
                "| c0 | landmark | SBL (v, e) | casmem (v, e) |", "|---|---|---|---|"]
    ours = {(0.0, k): v for k, v in pts0.items()}
    ours.update({(c0, k): v for c0, m in marks.items() for k, v in m.items()})
    for c0, lab, v, e in PUBLISHED:
        got = ours.get((c0, OURS_OF.get(lab, lab)))
        lines_md.append(f"| {c0:g} | {lab} | {v:g}" + (f", {e:g}" if e is not None else "") + " | "
                        + ("-" if got is None else f"{got[0]:.4f}, {got[1]:.4f}") + " |")
    lines_md += ["", "transition lines (c0: v):"] + [f"- {n}: " + ", ".join(f"{c:.3g}: {v:.4f}" for c, v in sorted(p))
                                                     for n, p in lines.items()]
    lines_md += ["- D^sto from the sweep (nested spheres at v = 0.56, splines): "
                 + ", ".join(f"{c:.3g}: {v:.4f}" for c, v in sorted(sweep_sto))]
    lines_md += ["", "C1^pear located (vesicle_sbl_lines; v, e on each mesh):"] + [
        f"- c0 {x['c0']:g}, {x['intervals']} intervals: v {x['v']:.7f}, e {x['e']:.5f} (bracket {x['bracket'][0]:.2f}"
        f"..{x['bracket'][1]:.2f}, mode antisymmetry {x['antisymmetry']:.1e}, {x['solves']} solves, {x['seconds']:.1f} s)"
        for x in X.get("C1^pear", [])]
    lines_md += ["", "D^sto (stomatocyte = oblate) and the oblate's loss of stability (vesicle_sbl_lines):"] + [
        f"- c0 {x['c0']:g}, {x['intervals']} intervals: D^sto v " + (f"{x['v']:.6f}, e {x['e']:.5f}" if "v" in x else "none")
        + f"; oblate unstable at v {x.get('oblate unstable v', math.nan):.6f}; stomatocyte found on v "
        f"{x['stomatocyte range'][0]:.4f}..{x['stomatocyte range'][1]:.4f} (up: {x['stomatocyte ends']['up']}, down: "
        f"{x['stomatocyte ends']['down']}; {x['seconds']:.0f} s)" for x in X.get("D^sto", [])]
    lines_md += ["- pear neck at 2 nm: " + ", ".join(f"{c:.3g}: {v:.4f} (L^pear: {cf.limit_shape_from_c0(c).v:.4f})"
                                                      for c, v in closures if c > cf.SYMMETRIC_LIMIT_C0)]
    # the two-sphere limit: how close the budding pear gets (each c0 > 2 sqrt 2 of PEARS)
    lines_md += ["", "budding pear against the two spheres of its own area and volume (closed_forms):",
                 "", "| c0 | v | neck (R0) | e | e two spheres | gap | (H1 + H2) R0 / c0 - 1 | L^pear v, e |",
                 "|---|---|---|---|---|---|---|---|"]
    with open(out / "budding.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["c0", "v", "neck_R0", "e", "e_two_spheres", "neck_condition_gap"])
        for c0 in PEARS:
            if c0 <= cf.SYMMETRIC_LIMIT_C0:
                continue
            L = cf.limit_shape_from_c0(c0)
            ok = [r for r in R[f"c0_{c0:g}_pear_down"][0] if r.get("status") == "ok"
                  and math.isfinite(num(r, "neck_radius_nm"))]
            for i, r in enumerate(ok):
                v = num(r, "reduced_volume")
                r1, r2 = cf.two_sphere_radii(v)
                e2 = cf.two_sphere_energy(r1, r2, c0)
                h1, h2 = (float(x) * R0 for x in r["pole_curvatures_per_nm"].split())
                row = (c0, v, num(r, "neck_radius_nm") / R0, num(r, "energy_reduced"), e2, (h1 + h2) / c0 - 1)
                w.writerow([repr(float(x)) for x in row])
                if i in (0, len(ok) // 2, len(ok) - 1):
                    lines_md.append(f"| {c0:g} | {v:.4f} | {row[2]:.4f} | {row[3]:.4f} | {e2:.4f} | {row[3] - e2:+.4f} "
                                    f"| {row[5]:+.4f} | {L.v:.4f}, {L.e:.4f} |")
    (out / "report.md").write_text("\n".join(lines_md) + "\n")
    print("\n".join(lines_md))
    print("figures: " + ", ".join(str(p) for p in made))


if __name__ == "__main__":
    main()
