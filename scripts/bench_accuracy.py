"""Mesh convergence of H(0) and the cost of a warm step: the data behind `solver.accuracy`.

For each scene (coat growth at lambda0 = 0.002, 0.02, 0.2 pN/nm; open buds of 10,000 and
18,000-20,000 nm^2; C0 = 0.02 1/nm, defaults otherwise) and mesh (intervals x Radau degree),
the relative error of H(0) against a 960 x 6 reference (every solution Newton-polished to
|R| <= 1e-12 on its own mesh, so the solver's tolerance does not enter; the reference agrees
with 640 x 6 to ~1e-11), and the CPU time of one warm continuation step (+100 nm^2, the
default fast path from a warm step's solution, kept mesh, best of 5).

    PYTHONPATH=. python3 scripts/bench_accuracy.py [--quick] [--out results/bench_accuracy]

Writes convergence.json and convergence.md (and prints them); the worst error over the scenes
per mesh is casmem.transcription.mesh.CONVERGENCE, from which `solver.accuracy` picks the
cheapest mesh (paste the printed table there after a rerun).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from casmem.model import config as cfgmod
from casmem.model.scene import Scene
from casmem.solvers.newton import newton_for
from casmem.solvers.scene_solver import SceneSolver

SCENES = ((0.002, 10000.0), (0.002, 20000.0), (0.02, 10000.0), (0.02, 18000.0), (0.2, 10000.0))
DEGREES = (2, 3, 4, 5, 6)
INTERVALS = (15, 20, 30, 40, 60, 80, 120, 160, 240, 320)
REF = (960, 6)
STEP = 100.0


def scene(tension, area, n, d) -> Scene:
    return Scene(cfgmod.resolve({}, {"membrane.tension": tension, "coat.area": area, "mesh.intervals": n,
                                     "mesh.degree": d, "solver.tol": 1e-12, "solver.max_iter": 200,
                                     "solver.error_every": 0}))


def polished(ss: SceneSolver, sol):
    """sol Newton-converged to |R| <= 1e-12 on its own mesh (H(0) without solver error)."""
    nk = newton_for(ss.structure)
    st = nk.state(sol)
    res = nk.correct(st.u, sol.p, tol=1e-12, fac=st.fac)
    if not res.converged:
        return sol
    z, lam = nk.unpack(res.u)
    w, lg, lx = nk.cp.to_original(z, lam, sol.p)
    return ss.problem.read(w, lg, lx, sol.p, "ok", "", "newton", 0, 0.0, res.residual)


def reach(tension, area, n, d):
    """(solver, solution at area - STEP, solution at area) on mesh n x d (the first a warm step
    itself, so that the timed step from it keeps its mesh, as most continuation steps do)."""
    sc = scene(tension, area - 2 * STEP, n, d)
    ss = SceneSolver(sc)
    sol = ss.solve(sc)
    if not sol.converged:             # a continuation from 10,000 nm^2
        sol = None
        for a in np.linspace(10000.0, area - 2 * STEP, 9):
            sol = ss.solve(scene(tension, float(a), n, d), sol)
            if not sol.converged:
                return ss, None, None
    sol = ss.solve(scene(tension, area - STEP, n, d), sol)
    if not sol.converged:
        return ss, None, None
    at = scene(tension, area, n, d)
    return ss, sol, ss.solve(at, sol)


def step_seconds(ss, tension, area, n, d, warm, repeats=5) -> float:
    at = scene(tension, area, n, d)
    best = np.inf
    for _ in range(repeats):
        t = time.process_time()
        ss.solve(at, warm)
        best = min(best, time.process_time() - t)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two scenes, degree 4 and 6, few meshes")
    ap.add_argument("--out", default="results/bench_accuracy")
    args = ap.parse_args(argv)
    scenes, degrees, intervals = SCENES, DEGREES, INTERVALS
    if args.quick:
        scenes, degrees, intervals = SCENES[2:4], (4, 6), (30, 60, 120)
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for tension, area in scenes:
        ss, _, ref = reach(tension, area, *REF)
        h_ref = polished(ss, ref).tip_curvature
        for d in degrees:
            for n in intervals:
                ss, warm, sol = reach(tension, area, n, d)
                if sol is None or not sol.converged:
                    rows.append(dict(tension=tension, area=area, degree=d, intervals=n, error=None, seconds=None))
                    continue
                err = abs(polished(ss, sol).tip_curvature / h_ref - 1)
                secs = step_seconds(ss, tension, area, n, d, warm)
                rows.append(dict(tension=tension, area=area, degree=d, intervals=n, error=err, seconds=secs))
                print(f"lambda0 {tension:g} area {area:g} {n:4d} x {d}: error {err:.2e}, "
                      f"step {secs * 1e3:.2f} ms", flush=True)
    with open(os.path.join(args.out, "convergence.json"), "w") as f:
        json.dump(rows, f, indent=1)
    md = table(rows, scenes, degrees, intervals)
    with open(os.path.join(args.out, "convergence.md"), "w") as f:
        f.write(md)
    print(md)
    print("CONVERGENCE = {")
    for d in degrees:
        worst = []
        for n in intervals:
            errs = [r["error"] for r in rows if r["degree"] == d and r["intervals"] == n]
            if errs and all(e is not None for e in errs):
                worst.append((n, float(f"{max(errs):.2g}")))
        print(f"    {d}: {tuple(worst)},")
    print("}")


def table(rows, scenes, degrees, intervals) -> str:
    out = ["| degree | intervals | " + " | ".join(f"{t:g} pN/nm, {a:g} nm^2" for t, a in scenes)
           + " | worst | ms per step |", "|" + "---|" * (len(scenes) + 4)]
    for d in degrees:
        for n in intervals:
            sel = [next((r for r in rows if (r["tension"], r["area"], r["degree"], r["intervals"]) == (t, a, d, n)), None)
                   for t, a in scenes]
            errs = [r["error"] if r else None for r in sel]
            cells = [f"{e:.1e}" if e is not None else "-" for e in errs]
            worst = max((e for e in errs if e is not None), default=None)
            secs = [r["seconds"] for r in sel if r and r["seconds"] is not None]
            out.append(f"| {d} | {n} | " + " | ".join(cells) + f" | {worst:.1e} | "
                       + (f"{1e3 * np.median(secs):.2f}" if secs else "-") + " |"
                       if worst is not None else f"| {d} | {n} | " + " | ".join(cells) + " | - | - |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.exit(main())
