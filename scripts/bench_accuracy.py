"""Run time versus error of the casmem NLP (warm-started re-solve, as in continuation) and of
scipy solve_bvp (casmem.bvp, natural edge, warm-started from a nearby NLP solution).

Scenes: coat growing at lambda0 = 0.002 and 0.02 pN/nm, coat areas 10000 and 18000 nm^2
(C0 = 0.02 1/nm, defaults otherwise). Error = |H(0) / H_ref(0) - 1| with H_ref from the NLP
at 960 intervals, degree 4, IPOPT tol 1e-12 (checked against solve_bvp at tol 1e-8).

    PYTHONPATH=. python scripts/bench_accuracy.py [--quick]

Writes results/bench/bench_accuracy.csv and results/bench/bench_accuracy.png and prints a
markdown table.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time

import numpy as np

from casmem.model import config as cfgmod
from casmem.model.scene import Scene
from casmem.solvers.scene_solver import SceneSolver
from casmem.verify.bvp import solve_shape_bvp
from casmem.verify.bvp import guess_from_solution

TENSIONS = (0.002, 0.02)
AREAS = (10000.0, 18000.0)
INTERVALS = (30, 60, 120, 240, 480)
DEGREES = (2, 3, 4)
BVP_TOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
REF = (960, 4)
REF_TOL = 1e-12      # IPOPT tol of the reference solve (the others: the default 1e-10)
STEP = 100.0          # nm^2: the warm start is the solution at coat.area - STEP
REPEAT = 3            # timing: best of REPEAT identical warm re-solves


def scene(tension, area, n, d):
    flat = {"membrane.tension": tension, "coat.area": area, "mesh.intervals": n, "mesh.degree": d}
    if (n, d) == REF:
        # the default IPOPT tol 1e-10 leaves an O(N) 1.5e-9 (480) .. 3e-9 (960) error in H(0);
        # 1e-12 brings the reference to ~1e-11 of solve_bvp (tol 1e-8)
        flat["solver.tol"] = REF_TOL
    return Scene(cfgmod.resolve({}, flat))


def reach(tension, area, n, d, cache):
    """A converged solution at `area` on mesh (n, d): a first solve, or a coat-area
    continuation from 10000 nm^2 if that fails (memoized per scene and mesh)."""
    key = (tension, area, n, d)
    if key in cache:
        return cache[key]
    sc = scene(tension, area, n, d)
    solver = SceneSolver(sc)
    sol = solver.solve(sc)
    if not sol.converged:
        sol = None
        for a in np.linspace(min(10000.0, area), area, max(2, int(abs(area - 10000.0) / 1000) + 1)):
            sc_a = scene(tension, float(a), n, d)
            nxt = solver.solve(sc_a, sol)
            if not nxt.converged:
                raise RuntimeError(f"no solution at {key}: {nxt.message}")
            sol = nxt
    cache[key] = sol
    return sol


def timed_nlp(tension, area, n, d, cache):
    warm = reach(tension, area - STEP, n, d, cache)
    sc = scene(tension, area, n, d)
    solver = SceneSolver(sc)
    best, sol = math.inf, None
    for _ in range(REPEAT):
        t = time.perf_counter()
        sol = solver.solve(sc, warm)
        best = min(best, time.perf_counter() - t)
    return sol, best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one scene, fewer meshes")
    ap.add_argument("--out", default="results/bench")
    args = ap.parse_args(argv)
    tensions, areas, intervals = TENSIONS, AREAS, INTERVALS
    if args.quick:
        tensions, areas, intervals = (0.02,), (10000.0,), (30, 120)
    os.makedirs(args.out, exist_ok=True)
    cache: dict = {}
    rows = []
    for lam in tensions:
        for area in areas:
            ref, ref_t = timed_nlp(lam, area, *REF, cache)
            assert ref.converged, ref.message      # "acceptable" at tol 1e-12
            h_ref = ref.tip_curvature
            dim = scene(lam, area, *REF).dimensionless()
            # the BVP's warm start: the NLP at the neighbouring coat area (240 x 4)
            g = guess_from_solution(reach(lam, area - STEP, 240, 4, cache))
            check = solve_shape_bvp(dim, g, edge="natural", tol=1e-8)
            ref_vs_bvp = abs(h_ref / check.tip_curvature - 1)
            print(f"lambda0={lam} area={area:g}: H_ref(0) R0 = {h_ref:.12f}, "
                  f"y_ref(0)/R0 = {ref.tip_height:.9f}; solve_bvp tol 1e-8 (status {check.code}) "
                  f"differs by {ref_vs_bvp:.1e} (rel.)", flush=True)
            rows.append(dict(tension=lam, area=area, method="nlp_ref", intervals=REF[0],
                             degree=REF[1], tol="", seconds=ref_t, ipopt_seconds=ref.seconds,
                             iterations=ref.iterations, nodes="", status=ref.status,
                             H0=ref.tip_curvature, rel_error=0.0, ref_vs_bvp=ref_vs_bvp))
            for d in DEGREES:
                for n in intervals:
                    sol, t = timed_nlp(lam, area, n, d, cache)
                    rows.append(dict(tension=lam, area=area, method="nlp", intervals=n, degree=d,
                                     tol="", seconds=t, ipopt_seconds=sol.seconds,
                                     iterations=sol.iterations, nodes="", status=sol.status,
                                     H0=sol.tip_curvature,
                                     rel_error=abs(sol.tip_curvature / h_ref - 1), ref_vs_bvp=""))
            for tol in BVP_TOLS:
                r = solve_shape_bvp(dim, g, edge="natural", tol=tol)
                rows.append(dict(tension=lam, area=area, method="bvp", intervals="", degree="",
                                 tol=tol, seconds=r.seconds, ipopt_seconds="", iterations="",
                                 nodes=r.n_nodes, status=r.code, H0=r.tip_curvature,
                                 rel_error=abs(r.tip_curvature / h_ref - 1), ref_vs_bvp=""))
    path = os.path.join(args.out, "bench_accuracy.csv")
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}")
    print_table(rows)
    plot(rows, os.path.join(args.out, "bench_accuracy.png"))


def print_table(rows):
    print("\n| lambda0 (pN/nm) | coat area (nm^2) | method | mesh / tol | s per step | iters / nodes | rel. error H(0) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        if r["method"] == "bvp":
            what, it = f"tol {r['tol']:.0e}", f"{r['nodes']} nodes (st {r['status']})"
        else:
            what, it = f"{r['intervals']} x {r['degree']}", f"{r['iterations']} it"
        err = "ref" if r["method"] == "nlp_ref" else f"{r['rel_error']:.1e}"
        print(f"| {r['tension']:g} | {r['area']:g} | {r['method']} | {what} | {r['seconds']:.3f} | {it} | {err} |")


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    scenes = sorted({(r["tension"], r["area"]) for r in rows})
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 4.0), squeeze=False)
    floor = 1e-16
    for ax, (lam, area) in zip(axes[0], scenes):
        sub = [r for r in rows if r["tension"] == lam and r["area"] == area]
        for d, m in zip(DEGREES, "osD"):
            pts = [(r["seconds"], max(r["rel_error"], floor)) for r in
                   sorted(sub, key=lambda r: r["intervals"] or 0)
                   if r["method"] == "nlp" and r["degree"] == d]      # joined in mesh order
            if pts:
                ax.loglog(*zip(*pts), m + "-", label=f"NLP degree {d}")
        pts = [(r["seconds"], max(r["rel_error"], floor)) for r in sub if r["method"] == "bvp"]
        if pts:
            ax.loglog(*zip(*pts), "k^--", label="solve_bvp (tol 1e-4..1e-8)")
        ax.set_title(f"lambda0 = {lam:g} pN/nm, coat {area:g} nm$^2$", fontsize=9)
        ax.set_xlabel("seconds per continuation step")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("relative error in H(0)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
