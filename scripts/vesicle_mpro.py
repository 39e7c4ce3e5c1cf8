"""Prolate-1 held up-down symmetric (vesicle.symmetric) through its fold in v, M^pro, and the
symmetric prolate-2 below it (docs/vesicles.md, "Prolate-1 through M^pro"), against SBL 1991's
Figs. 11 (c0 = 2.4) and 13 (c0 = 3).

    nice python3 scripts/vesicle_mpro.py [--meshes 120 240] [--c0 2.4 3] [--out DIR] [--no-p2]

- M^pro: configs/vesicle-prolate-symmetric.yaml's trace (the area difference held, from v = 0.75,
  at c0 = 3 from 0.80) on each mesh; the fold is the tracer's (a root of the held stiffness).
- prolate-2 (c0 = 2.4): the symmetric prolate from v = 0.69, walked up in v; its minimum of e is
  the root of the pressure multiplier p (de/dv = -p / 3: e = E* / 2 and the volume row is
  V - 2 v / 3 in units of 2 pi R0^3), checked by central differences of e on the rows; C^pear on
  it, where the free problem's softest antisymmetric mode (vesicle_stability.softest_modes on
  the symmetric solution as a point of the free problem, vesicle_stability.as_free) crosses
  zero, by Brent.
- fold_check (c0 = 2.4): the fold again from the symmetric free problem walked down in v, with
  nothing held (the minimum of a cubic v(m), the KKT matrix's eigenvalue nearest zero).
Writes DIR/mpro.json, DIR/mpro.md (the table) and DIR/mpro.png (e(v)).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import casmem  # noqa: E402
from casmem.solvers.scene_solver import SceneSolver  # noqa: E402
from casmem.solvers.vesicle_stability import as_free, softest_modes  # noqa: E402

R0 = 100.0
KAPPA = 160.0                  # SBL's kappa = k / 2 (k = 320 pN nm, the membrane's default)
KBT = 4.114
CONFIG = ROOT / "configs" / "vesicle-prolate-symmetric.yaml"
V = "vesicle.reduced_volume"
SBL = {"M^pro 2.4": (0.705, 0.068), "prolate-2 minimum 2.4": (0.700, 0.037), "M^pro 3": (0.707, 0.100),
       "C^pear 2.4 (docs, walked)": (0.70551, 0.04025)}


def e_of_kbt(E_kbt: float) -> float:
    """SBL's reduced energy e = E / (8 pi kappa) of an energy in kBT."""
    return E_kbt * KBT / (8 * math.pi * KAPPA)


def e_of(sol) -> float:
    return 0.5 * sol.energies["helfrich"]


def m_pro(c0: float, intervals: int) -> dict:
    """The traced fold of prolate-1 (configs/vesicle-prolate-symmetric.yaml at c0, on `intervals`)."""
    t0 = time.perf_counter()
    start = 0.75 if c0 < 2.7 else 0.80
    run = casmem.scan(str(CONFIG), set={"membrane.spontaneous_curvature": c0 / (2 * R0), "mesh.intervals": intervals,
                                        "scan.start": start, "scan.steps": 13 if c0 < 2.7 else 23})
    folds = [f.as_dict() for f in run.folds]
    folds = [f for f in folds if f["parameter"] == V and f.get("turn") == "minimum"]
    if not folds:
        raise RuntimeError(f"c0 = {c0}, {intervals} intervals: no fold in v traced ({run.message})")
    f = folds[0]
    rows = [(float(r["reduced_volume"]), float(r["energy_reduced"]), float(r["reduced_area_difference"]), r["branch"])
            for r in run.rows if r.get("status") == "ok"]
    return {"c0": c0, "intervals": intervals, "v": f["value"], "e": e_of_kbt(f["energy_total_kBT"]),
            "m": f["held_displacement_nm"] / R0, "method": f["method"], "rows": rows,
            "seconds": time.perf_counter() - t0}


def fold_check(c0: float, intervals: int, v_fold: float, v0: float = 0.75) -> dict:
    """An independent check of the traced fold: the symmetric free problem (no area difference
    held) walked down in v by the scene solver (re-meshed each step) to 2e-5 above `v_fold`, a
    cubic v(m) through the last four points and its minimum, and the KKT matrix's eigenvalue
    nearest zero there (critical_mode: its symmetry, and the m where the secant of the last two
    crosses zero)."""
    from casmem.solvers.vesicle_stability import critical_mode
    t0 = time.perf_counter()
    sc, solver, sol = started(v0, c0, intervals, "prolate-1")
    pts = []
    for v in np.r_[np.linspace(v0, v_fold + 2e-3, 25), v_fold + np.array([1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5])]:
        sol = solver.solve(sc.with_value(V, float(v)), sol)
        if not sol.converged:
            raise RuntimeError(f"c0 = {c0}: v = {v}: {sol.message}")
        mode = critical_mode(sol)
        pts.append((float(v), sol.vesicle["reduced_area_difference"], mode.eigenvalue, mode.antisymmetry))
    v, m, lam, anti = (np.array(c) for c in zip(*pts[-4:]))
    c = np.polyfit(m, v, 3)
    r = np.roots(np.polyder(c))
    r = r[np.isreal(r)].real
    m_min = float(r[np.argmin(abs(r - m[-1]))]) if r.size else math.nan
    m_lam = float(m[-1] - lam[-1] * (m[-1] - m[-2]) / (lam[-1] - lam[-2]))
    return {"c0": c0, "intervals": intervals, "points": pts, "m_min": m_min, "v_min": float(np.polyval(c, m_min)),
            "m_eigenvalue_root": m_lam, "v_eigenvalue_root": float(np.polyval(c, m_lam)),
            "max_antisymmetry": float(anti.max()), "seconds": time.perf_counter() - t0}


def symmetric_scene(v: float, c0: float, intervals: int, symmetric: bool = True):
    return casmem.scene({"geometry": "vesicle",
                         "vesicle": {"area": 4 * math.pi * R0 ** 2, "reduced_volume": v, "start_shape": "prolate",
                                     "symmetric": symmetric},
                         "membrane": {"bending_rigidity": 2 * KAPPA, "spontaneous_curvature": c0 / (2 * R0)},
                         "mesh": {"intervals": intervals}, "solver": {"error_every": 0}})


def started(v0: float, c0: float, intervals: int, what: str):
    """(scene, its solver, the solution at v0) of the symmetric prolate at c0; RuntimeError if
    the first solve fails."""
    sc = symmetric_scene(v0, c0, intervals)
    solver = SceneSolver(sc)
    sol = solver.solve(sc)
    if not sol.converged:
        raise RuntimeError(f"c0 = {c0}: {what} at v = {v0}: {sol.message}")
    return sc, solver, sol


def antisymmetric_softest(sol) -> float:
    return float(softest_modes(as_free(sol), k=1)["antisymmetric"][0])


def prolate2(c0: float, intervals: int, v0: float = 0.690, v1: float = 0.707, step: float = 0.001,
             cpear: bool = True, cpear_from: float = 0.703) -> dict:
    """prolate-2 held symmetric from v0 up to v1 (module docstring)."""
    from scipy.optimize import brentq
    t0 = time.perf_counter()
    sc, solver, sol = started(v0, c0, intervals, "prolate-2")
    rows = []
    for v in np.arange(v0, v1 + 0.5 * step, step):
        sol = solver.solve(sc.with_value(V, float(v)), sol)
        if not sol.converged:
            break
        rows.append((float(v), e_of(sol), sol.vesicle["pressure"], sol.vesicle["reduced_area_difference"], sol))
    vs = np.array([r[0] for r in rows])
    ps = np.array([r[2] for r in rows])
    i = int(np.argmax(np.sign(ps[1:]) != np.sign(ps[:-1])))
    near = {"sol": rows[i][4]}
    nodes = near["sol"].alpha_nodes

    def at(v):                                   # on fixed nodes: a smooth function of v
        p, _ = solver.parameters(sc.with_value(V, v), nodes=nodes)
        s = solver.ipopt.solve(p, near["sol"].w, near["sol"].lam_g, near["sol"].lam_x)
        if not s.converged:
            raise RuntimeError(f"v = {v}: {s.message}")
        return s
    v_min = brentq(lambda v: at(v).vesicle["pressure"], vs[i], vs[i + 1], xtol=1e-10)
    s_min = at(v_min)
    out = {"c0": c0, "intervals": intervals, "v_min": v_min, "e_min": e_of(s_min),
           "m_min": s_min.vesicle["reduced_area_difference"],
           "rows": [(r[0], r[1], r[2], r[3]) for r in rows]}
    # de/dv = -p / 3 (module docstring): central differences of e on fixed nodes, Richardson-
    # extrapolated (e''' ~ 1e4 here: a plain difference at h = 1e-4 is off by ~2e-5)
    def slope(v, h=1e-4):
        d = lambda h: (e_of(at(v + h)) - e_of(at(v - h))) / (2 * h)
        return (4 * d(h) - d(2 * h)) / 3
    out["dedv_check"] = [(v, slope(v), -at(v).vesicle["pressure"] / 3) for v in (0.695, v_min, 0.703)]
    if cpear:
        a, rs = [], [r for r in rows if r[0] >= cpear_from - 1e-12]     # (dense: only near it)
        for r in rs:
            a.append((r[0], antisymmetric_softest(r[4])))
            if len(a) > 1 and np.sign(a[-1][1]) != np.sign(a[-2][1]):
                break
        out["antisymmetric_softest"] = a
        if len(a) > 1 and np.sign(a[-1][1]) != np.sign(a[-2][1]):
            k = len(a) - 2
            near["sol"] = rs[k][4]
            nodes = near["sol"].alpha_nodes
            v_c = brentq(lambda v: antisymmetric_softest(at(v)), a[k][0], a[k + 1][0], xtol=1e-6)
            out["cpear"] = {"v": v_c, "e": e_of(at(v_c))}
    out["seconds"] = time.perf_counter() - t0
    return out


def table(res: dict) -> str:
    pair = lambda t: f"{t[0]:g}, {t[1]:g}"
    lines = ["| quantity | SBL (v, e), as read | intervals | casmem v | casmem e | m | seconds |",
             "|---|---|---|---|---|---|---|"]
    for r in res["mpro"]:
        lines.append(f"| fold of prolate-1 (M^pro), c0 = {r['c0']:g} | {pair(SBL['M^pro ' + format(r['c0'], 'g')])} | "
                     f"{r['intervals']} | {r['v']:.9f} | {r['e']:.7f} | {r['m']:.6f} | {r['seconds']:.0f} |")
    for r in res.get("prolate2", []):
        lines.append(f"| prolate-2 minimum of e (p = 0), c0 = {r['c0']:g} | {pair(SBL['prolate-2 minimum 2.4'])} | "
                     f"{r['intervals']} | {r['v_min']:.9f} | {r['e_min']:.7f} | {r['m_min']:.6f} | {r['seconds']:.0f} |")
        if "cpear" in r:
            lines.append(f"| C^pear on prolate-2, c0 = {r['c0']:g} | 0.705, 0.041 | {r['intervals']} | "
                         f"{r['cpear']['v']:.7f} | {r['cpear']['e']:.6f} | - | (in the row above) |")
    return "\n".join(lines) + "\n"


def figure(res: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2))
    mpro = [r for r in res["mpro"] if r["c0"] == 2.4][:1]          # (the meshes agree: one drawn)
    names = {"stable": "prolate-1 held symmetric (the traced rows)", "unstable": "past M^pro (unstable at fixed v)"}
    for r in mpro:
        for br, style in (("stable", "-"), ("unstable", "--")):
            pts = [(v, e) for v, e, m, b in r["rows"] if b == br]
            if pts:
                ax.plot(*zip(*pts), style, color="C0", lw=1.2, label=names[br])
        ax.plot(r["v"], r["e"], "o", color="C0", label=f"M^pro ({r['intervals']} intervals)")
    for r in res.get("prolate2", [])[:1]:
        ax.plot([x[0] for x in r["rows"]], [x[1] for x in r["rows"]], "-", color="C1", label="prolate-2 held symmetric")
        ax.plot(r["v_min"], r["e_min"], "o", color="C1", label="its minimum (p = 0)")
        if "cpear" in r:
            ax.plot(r["cpear"]["v"], r["cpear"]["e"], "s", color="C2", label="C^pear on prolate-2")
    ax.plot(0.71489, 0.0833, "^", color="C3", label="C1^pear (docs)")
    for k in ("M^pro 2.4", "prolate-2 minimum 2.4"):
        ax.plot(*SBL[k], "x", color="k")
    ax.plot([], [], "x", color="k", label="SBL Fig. 11 (as read)")
    ax.set_xlabel("reduced volume v")
    ax.set_ylabel("e = E / (8 pi kappa)")
    ax.set_title("c0 = 2.4: prolate-1 through M^pro")
    ax.set_xlim(0.688, 0.752)
    ax.set_ylim(0.03, 0.16)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--meshes", type=int, nargs="*", default=[120, 240])
    ap.add_argument("--c0", type=float, nargs="*", default=[2.4, 3.0])
    ap.add_argument("--p2-meshes", type=int, nargs="*", default=[120, 240])
    ap.add_argument("--no-cpear", action="store_true")
    ap.add_argument("--out", default="results/vesicle_mpro")
    ap.add_argument("--replot", action="store_true", help="only the table and figure from DIR/mpro.json")
    a = ap.parse_args()
    t0 = time.perf_counter()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.replot:
        res = json.loads((out / "mpro.json").read_text())
        (out / "mpro.md").write_text(table(res))
        figure(res, out / "mpro.png")
        print(table(res))
        return
    res = {"mpro": [], "prolate2": []}
    for c0 in a.c0:
        for n in a.meshes if a.meshes else ():
            r = m_pro(c0, n)
            res["mpro"].append(r)
            print(json.dumps({k: v for k, v in r.items() if k != "rows"}), flush=True)
    res["fold_check"] = []
    for r in [r for r in res["mpro"] if r["c0"] == 2.4]:
        res["fold_check"].append(fold_check(2.4, r["intervals"], r["v"]))
        print(json.dumps({k: v for k, v in res["fold_check"][-1].items() if k != "points"}), flush=True)
    for n in a.p2_meshes:
        r = prolate2(2.4, n, cpear=not a.no_cpear and n == a.p2_meshes[0])     # (dense: the first mesh)
        res["prolate2"].append(r)
        print(json.dumps({k: v for k, v in r.items() if k not in ("rows", "antisymmetric_softest")}), flush=True)
    res["seconds"] = time.perf_counter() - t0
    (out / "mpro.json").write_text(json.dumps(res, indent=1, default=float))
    (out / "mpro.md").write_text(table(res))
    figure(res, out / "mpro.png")
    print(table(res))
    print(f"total {res['seconds']:.1f} s")


if __name__ == "__main__":
    main()
