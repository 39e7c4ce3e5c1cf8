"""Is there a pear branch at c0 = 0 in the spontaneous-curvature model (Seifert, Berndl & Lipowsky,
Phys. Rev. A 44, 1182 (1991))? docs/vesicles.md, "The pear branch at c0 = 0":

    nice python3 scripts/vesicle_pear_c0_0.py [--out DIR] [--meshes 120,240] (stability_loss, the pitchforks in c0) [--skip-branches]

1. **The prolate at c0 = 0 walked down in v** from 0.99 to V_MIN (steps of 0.01, the scene
   solver's warm steps, each tested for a saddle by det K's sign), with stability_loss
   (casmem.solvers.vesicle_stability, as for C1^pear in scripts/vesicle_sbl_lines.py): a saddle
   would be a pear's pitchfork. Every MODES_EVERY steps the dense inertia of the KKT matrix
   (casmem.solvers.stability.free_inertia: the number of unstable modes, whatever their parity)
   and the softest symmetric and antisymmetric modes (vesicle_stability.softest_modes). The oblate
   the same way (its loss of stability is to the stomatocyte's mode).
2. **Where a pear does exist at fixed v**: the pear at (v, c0) of PEAR_STARTS traced in c0 down
   towards 0 (scan.method trace in membrane.spontaneous_curvature, the area difference held):
   its lowest c0 (the fold: M^pear at that v), the unstable pear back up to prolate-1, then the
   prolate down to c0 = 0. Beside it, prolate-1 at that v walked up in c0 from 0 to its loss of
   stability (stability_loss in c0): the pitchfork the unstable pear ends on; the same walk at
   MORE_PITCHFORK_V (no trace).
3. The two-sphere limit at c0 = 0 (casmem.verify.closed_forms): no outside-bud limit shape
   (1/r1 + 1/r2 = c0 has no positive radii below c0 = 2 sqrt 2); two spheres have e = 2.
4. e(v) at c0 = 0 from the shipped configs (vesicle-prolate, -oblate, -stomatocyte).

Writes OUT/pear_c0_0.json, OUT/table.md and OUT/pear_c0_0.png.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import casmem  # noqa: E402
from casmem.solvers.scene_solver import SceneSolver  # noqa: E402
from casmem.solvers.stability import free_inertia  # noqa: E402
from casmem.solvers.vesicle_stability import softest_modes, stability_loss  # noqa: E402
from casmem.verify import closed_forms as cf  # noqa: E402
from vesicle_sbl_lines import R0, C, V, asymmetry, row_of, vesicle_scene  # noqa: E402

V_MIN = 0.45
MODES_EVERY = 5
MODE_MESHES = (60, 120)     # the dense inertia and softest modes (N lambda agrees between them; 240 is ~60 s a row)
# (v, the c0 of a stable pear there, from the pear start shape): the pear families traced in c0
PEAR_STARTS = ((0.72, 2.6), (0.75, 2.4), (0.80, 2.8), (0.85, 3.1), (0.90, 3.3))
TRACE_INTERVALS = 160
# further v at which prolate-1 is walked up in c0 from 0 to its first loss of stability (no trace)
MORE_PITCHFORK_V = (0.5, 0.6, 0.65, 0.69, 0.95)
C_OF = lambda c0: c0 / (2.0 * R0)       # membrane.spontaneous_curvature (1/nm) of c0 = 2 C R0


# ============================================================================ 1. symmetric branches
def walked_down(shape, intervals, v_min=V_MIN, every=MODES_EVERY, modes=True):
    """The c0 = 0 branch of `shape` from v = 0.99 down to v_min (steps of 0.01): a row per
    step (v, e, pole-curvature asymmetry) and, every `every` steps, the dense inertia's unstable
    modes and the softest modes' N * eigenvalues; ends early at a failed step (a saddle included).
    Returns (that dict, the scene at v = 0.99, the last solution)."""
    sc = vesicle_scene(0.99, 0.0, shape, intervals)
    eq = casmem.solve(sc.cfg)
    if not eq.success:
        raise RuntimeError(f"{shape} at v = 0.99: {eq.message}")
    solver, sol, rows, end = SceneSolver(sc), eq.solution, [], "reached v_min"
    for i, v in enumerate(np.round(np.arange(0.99, v_min - 1e-9, -0.01), 10)):
        s = sc.with_value(V, float(v))
        if i:
            nxt = solver.solve(s, sol)
            if not nxt.converged:
                end = f"v = {v:.2f}: {nxt.message}"
                break
            sol = nxt
        r = row_of(s, sol)
        row = {"v": float(v), "e": r["energy_reduced"], "asymmetry": asymmetry(r)}
        if modes and i % every == 0:
            soft = softest_modes(sol, k=1)
            row.update({"unstable modes": free_inertia(s, sol).unstable_modes,
                        "softest symmetric": float(soft["symmetric"][0]),
                        "softest antisymmetric": float(soft["antisymmetric"][0])})
        rows.append(row)
    return {"shape": shape, "intervals": intervals, "rows": rows, "end": end}, sc, sol


def loss_of_stability(shape, intervals, key=V, step=-0.01, limit=V_MIN, v=0.99, c0=0.0):
    """stability_loss of the `shape` branch from (v, c0) in `key`: the located point, or what
    stopped it (no saddle before `limit`)."""
    t0 = time.perf_counter()
    sc = vesicle_scene(v, c0, shape, intervals)
    eq = casmem.solve(sc.cfg)
    try:
        L = stability_loss(sc, key, eq.solution, step, limit)
    except ValueError as exc:
        return {"shape": shape, "intervals": intervals, "key": key, "none": str(exc),
                "seconds": time.perf_counter() - t0}
    r = row_of(sc.with_value(key, L.value), L.solution)
    return {"shape": shape, "intervals": intervals, "key": key, "value": L.value, "e": r["energy_reduced"],
            "antisymmetry": L.mode.antisymmetry, "bracket": list(L.bracket), "solves": L.solves,
            "seconds": time.perf_counter() - t0}


def first_loss_in_c0(v, intervals, c0_max=10.0):
    """pitchfork_in_c0, or what stopped it (no saddle up to c0_max, a failed step)."""
    t0 = time.perf_counter()
    try:
        return pitchfork_in_c0(v, intervals, c0_max)
    except ValueError as exc:
        return {"v": v, "intervals": intervals, "none": str(exc), "seconds": time.perf_counter() - t0}


def pitchfork_in_c0(v, intervals, c0_max=8.0):
    """prolate-1 at v walked up in c0 from 0 (steps of 0.1; the prolate at (v, 0) reached from
    v = 0.99) to where it loses its stability (stability_loss in c0): c0* and e there."""
    t0 = time.perf_counter()
    walk, sc, sol = walked_down("prolate", intervals, v_min=v, modes=False)
    scv = sc.with_value(V, walk["rows"][-1]["v"])
    L = stability_loss(scv, C, sol, C_OF(0.1), C_OF(c0_max))
    r = row_of(scv.with_value(C, L.value), L.solution)
    return {"v": v, "intervals": intervals, "c0": 2 * R0 * L.value, "e": r["energy_reduced"],
            "antisymmetry": L.mode.antisymmetry, "solves": L.solves, "e at c0 = 0": walk["rows"][-1]["e"],
            "seconds": time.perf_counter() - t0}


# ============================================================================ 2. pear families
def pear_family(v, c0, intervals=TRACE_INTERVALS):
    """The pear at (v, c0) traced in c0 towards 0 at fixed v (the area difference held): its rows
    (c0, e, m, asymmetry, neck, branch), its folds in c0, and the last row's c0."""
    cfg = {"name": f"pear family at v = {v}", "geometry": "vesicle",
           "vesicle": {"area": 4 * math.pi * R0 ** 2, "reduced_volume": v, "start_shape": "pear"},
           "membrane": {"bending_rigidity": 320.0, "spontaneous_curvature": C_OF(c0)},
           "mesh": {"intervals": intervals},
           "scan": {"parameter": C, "start": C_OF(c0), "stop": 0.0, "steps": 25, "method": "trace"}}
    t0 = time.perf_counter()
    run = casmem.scan(cfg)
    rows = [{"c0": r["reduced_spontaneous_curvature"], "e": r["energy_reduced"],
             "m": r["reduced_area_difference"], "asymmetry": asymmetry(r), "neck_nm": r["neck_radius_nm"],
             "branch": r["branch"]} for r in run.rows]
    folds = [{"turn": f.turn, "c0": 2 * R0 * f.value, "method": f.method} for f in run.folds]
    return {"v": v, "start c0": c0, "intervals": intervals, "rows": rows, "folds": folds,
            "status": str(run.status), "seconds": time.perf_counter() - t0}


def lowest_pear_c0(fam):
    """The lowest c0 of a traced family's asymmetric rows and its fold there (None if none)."""
    mins = [f["c0"] for f in fam["folds"] if f["turn"] == "minimum"]
    return min(mins) if mins else None


# ============================================================================ 3. two spheres
def two_sphere_check(vs=(0.71, 0.75, 0.8, 0.9, 0.99)):
    """At c0 = 0: the outside two-sphere limit shape's c0 (1/r1 + 1/r2) at each v, and e of the
    two spheres (2 at c0 = 0 whatever v)."""
    out = []
    for v in vs:
        r1, r2 = cf.two_sphere_radii(v, "pear")
        out.append({"v": v, "r1": r1, "r2": r2, "L^pear c0": cf.limit_shape_c0(r1, r2, "pear"),
                    "e two spheres at c0 = 0": cf.two_sphere_energy(r1, r2, 0.0, "pear")})
    return out


# ============================================================================ 4. c0 = 0 branches
def shipped_branches():
    """e(v) of the c0 = 0 prolate, oblate and stomatocyte from the shipped configs (the
    stomatocyte's rows while it is one: asymmetric, before it jumps onto the oblate)."""
    out = {}
    for name in ("prolate", "oblate", "stomatocyte"):
        t0 = time.perf_counter()
        run = casmem.scan(str(ROOT / "configs" / f"vesicle-{name}.yaml"))
        rows = [r for r in run.rows if r["status"] == "ok"]
        if name == "stomatocyte":
            keep = []
            for r in rows:
                if asymmetry(r) < 1e-4:
                    break
                keep.append(r)
            rows = keep
        out[name] = {"v": [r["reduced_volume"] for r in rows], "e": [r["energy_reduced"] for r in rows],
                     "seconds": time.perf_counter() - t0}
    return out


# ============================================================================ output
def table(res) -> str:
    L = ["## The prolate and oblate at c0 = 0: stability", "",
         "| branch | intervals | stability_loss (walk 0.99 -> %.2f) | s |" % V_MIN, "|---|---|---|---|"]
    for x in res["losses"]:
        what = (f"v = {x['value']:.7f}, e = {x['e']:.5f}, antisymmetry {x['antisymmetry']:.1e}" if "value" in x
                else x["none"])
        L.append(f"| {x['shape']} | {x['intervals']} | {what} | {x['seconds']:.0f} |")
    L += ["", "| branch, intervals | v | e | unstable modes (dense inertia) | N lambda_min symmetric | "
          "N lambda_min antisymmetric |", "|---|---|---|---|---|---|"]
    for w in res["walks"]:
        for r in w["rows"]:
            if "unstable modes" in r:
                L.append(f"| {w['shape']}, {w['intervals']} | {r['v']:.2f} | {r['e']:.5f} | {r['unstable modes']} | "
                         f"{r['softest symmetric']:.4f} | {r['softest antisymmetric']:.4f} |")
    L += ["", "## Pear families at fixed v, traced in c0 (area difference held)", "",
          "| v | from c0 | lowest c0 (fold) | e there | highest asymmetric c0 | prolate-1's pitchfork c0* (intervals) | "
          "e of the prolate at c0 = 0 | trace s |", "|---|---|---|---|---|---|---|---|"]
    forks = {}
    for p in res["pitchforks"]:
        forks.setdefault(p["v"], []).append(p)
    for f in res["families"]:
        asym = [r for r in f["rows"] if r["asymmetry"] > 1e-4]
        lo = lowest_pear_c0(f)
        e_lo = min(asym, key=lambda r: r["c0"])["e"] if asym else math.nan
        hi = max(r["c0"] for r in asym) if asym else math.nan
        pf = ", ".join(f"{p['c0']:.6f} ({p['intervals']})" for p in forks.get(f["v"], []))
        p0 = forks.get(f["v"])
        e0 = f"{p0[0]['e at c0 = 0']:.5f}" if p0 else "-"
        L.append(f"| {f['v']} | {f['start c0']} | {'-' if lo is None else f'{lo:.5f}'} | {e_lo:.5f} | {hi:.5f} | "
                 f"{pf or '-'} | {e0} | {f['seconds']:.0f} |")
    L += ["", "## prolate-1 walked up in c0 at further v", "", "| v | intervals | c0* | e | antisymmetry | s |",
          "|---|---|---|---|---|---|"]
    for p in res.get("more pitchforks", []):
        what = (f"{p['c0']:.7f} | {p['e']:.5f} | {p['antisymmetry']:.1e}" if "c0" in p else f"{p['none']} | - | -")
        L.append(f"| {p['v']} | {p['intervals']} | {what} | {p['seconds']:.1f} |")
    L += ["", "## Two spheres at c0 = 0", "", "| v | r1 | r2 | L^pear c0 = 1/r1 + 1/r2 | e (c0 = 0) |",
          "|---|---|---|---|---|"]
    for t in res["two spheres"]:
        L.append(f"| {t['v']} | {t['r1']:.5f} | {t['r2']:.5f} | {t['L^pear c0']:.4f} | "
                 f"{t['e two spheres at c0 = 0']:.12g} |")
    return "\n".join(L) + "\n"


def figure(res, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, c, b) = plt.subplots(1, 3, figsize=(17, 4.8))
    for name, st in (("prolate", "C0-"), ("oblate", "C1-"), ("stomatocyte", "C2-")):
        br = res.get("branches", {}).get(name)
        if br:
            a.plot(br["v"], br["e"], st, label=name)
    w = [x for x in res["walks"] if x["shape"] == "prolate"]
    if w and not res.get("branches"):
        a.plot([r["v"] for r in w[0]["rows"]], [r["e"] for r in w[0]["rows"]], "C0-", label="prolate")
    vs = np.linspace(cf.SYMMETRIC_LIMIT_V, 1.0, 50)
    a.plot(vs, [2.0] * vs.size, "k--", lw=1, label="two spheres (e = 2): no limit shape at c0 = 0")
    for x in res["losses"]:
        if x["shape"] == "oblate" and "value" in x:
            a.plot([x["value"]], [x["e"]], "C1v", ms=8, label=f"oblate unstable (v = {x['value']:.4f})")
            break
    a.set(xlabel="reduced volume v", ylabel="e = E / (8 pi kappa)", xlim=(0.5, 1.0),
          title="c0 = 0: no pear (the prolate stays a strict minimizer)")
    a.legend(fontsize=8)
    for w, st in zip(res["walks"], ("C0o--", "C0s-")):
        rows = [r for r in w["rows"] if "unstable modes" in r]
        for kind, col in (("antisymmetric", "C3"), ("symmetric", "C2")):
            c.plot([r["v"] for r in rows], [r[f"softest {kind}"] for r in rows], st[:2].replace("C0", col) + st[2:],
                   mfc="none", label=f"{kind}, {w['intervals']} intervals")
    c.axhline(0.0, color="k", lw=0.8)
    c.set(xlabel="reduced volume v", ylabel="N lambda_min of the reduced Hessian",
          title="the c0 = 0 prolate's softest modes (0 unstable: dense inertia)", xlim=(0.45, 1.0))
    c.legend(fontsize=8)
    for f in res["families"]:
        asym = [r for r in f["rows"] if r["asymmetry"] > 1e-4]
        b.plot([f["v"]] * len(asym), [r["c0"] for r in asym], "C3.", ms=4)
        lo = lowest_pear_c0(f)
        if lo is not None:
            b.plot([f["v"]], [lo], "C3v", ms=8)
    for p in res["pitchforks"] + [p for p in res.get("more pitchforks", []) if "c0" in p]:
        b.plot([p["v"]], [p["c0"]], "ks", mfc="none", ms=8)
    for p in res["pitchforks"] + res.get("more pitchforks", []):     # the prolate stable from c0 = 0 up
        top = p.get("c0", 10.0 if "no saddle" in p.get("none", "") else None)
        if top is not None:
            b.plot([p["v"]] * 2, [0.0, top], "C0-", lw=0.8, alpha=0.5)
    vl = np.linspace(cf.SYMMETRIC_LIMIT_V + 1e-6, 0.95, 80)
    b.plot(vl, cf.limit_line(vl), "k-", lw=1, label="L^pear (1/r1 + 1/r2 = c0)")
    b.axhline(0.0, color="C0", lw=2, label="c0 = 0")
    b.plot([], [], "C3.", label="traced pears (asymmetric rows)")
    b.plot([], [], "C3v", label="lowest c0 of the pear family (its fold)")
    b.plot([], [], "ks", mfc="none", label="prolate-1's pitchfork (stability_loss in c0)")
    b.plot([], [], "C0-", lw=0.8, alpha=0.5, label="prolate stable from c0 = 0 (walked up in c0)")
    b.set(xlabel="reduced volume v", ylabel="c0 = 2 C R0", title="where pears exist at fixed v",
          ylim=(-0.3, 10.3), xlim=(0.45, 1.0))
    b.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "vesicle-pear-c0-0"))
    ap.add_argument("--meshes", default="120,240")
    ap.add_argument("--skip-branches", action="store_true", help="no runs of the shipped c0 = 0 configs")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    meshes = [int(x) for x in a.meshes.split(",")]
    path = out / "pear_c0_0.json"
    res = json.loads(path.read_text()) if path.exists() else {}
    t0 = time.perf_counter()

    def part(name, fn):
        if name not in res:
            t = time.perf_counter()
            res[name] = fn()
            path.write_text(json.dumps(res, indent=1))
            print(f"{name}: {time.perf_counter() - t:.0f} s", flush=True)

    part("two spheres", two_sphere_check)
    part("losses", lambda: [loss_of_stability(s, n) for s in ("prolate", "oblate") for n in meshes])
    part("walks", lambda: [walked_down("prolate", n)[0] for n in MODE_MESHES])
    part("families", lambda: [pear_family(v, c0) for v, c0 in PEAR_STARTS])
    part("pitchforks", lambda: [pitchfork_in_c0(v, n) for v, _ in PEAR_STARTS for n in meshes])
    part("more pitchforks", lambda: [first_loss_in_c0(v, n) for v in MORE_PITCHFORK_V for n in meshes])
    if not a.skip_branches:
        part("branches", shipped_branches)
    (out / "table.md").write_text(table(res))
    figure(res, out / "pear_c0_0.png")
    print(table(res))
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
