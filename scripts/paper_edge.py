"""The paper's edge condition (membrane.edge_condition: paper), measured: its agreement with the
paper-edge shape equations, its gap to the natural edge, and what it costs in a scan.

    PYTHONPATH=. python3 scripts/paper_edge.py [--intervals 240] [--scans coat-growth-low-tension ...]

1. Single scenes (10,000 nm^2 of coat at 0.002, 0.02, 0.2 pN/nm, and the stiff coat,
   k_coat = 2400 pN nm, at 0.02): the NLP with each edge condition against solve_bvp (tol 1e-9)
   with the same one, NLP/BVP - 1 in H(0); the natural - paper gap of the BVPs; lambda(edge)
   against lambda0 and lam_e, the coefficient of the edge work at the fixed point.
2. Scans (default: the low and intermediate coat-growth configs): NLP solves per step (counted
   by wrapping casmem.solvers.ipopt.Ipopt.solve), IPOPT iterations, wall seconds and the
   largest |lambda(edge)/lambda0 - 1| with each edge condition.
"""
from __future__ import annotations

import argparse
import time
import warnings

import casmem
from casmem.model import config as cfgmod
from casmem.model.scene import Scene
from casmem.solvers import ipopt as ipopt_mod
from casmem.solvers.scene_solver import SceneSolver
from casmem.verify.bvp import guess_from_solution, solve_shape_bvp

SCENES = {"0.002 pN/nm": {"membrane.tension": 0.002}, "0.02 pN/nm": {"membrane.tension": 0.02},
          "0.2 pN/nm": {"membrane.tension": 0.2},
          "stiff coat, 0.02 pN/nm": {"membrane.tension": 0.02, "coat.bending_rigidity": 2400.0}}


def agreement(intervals: int) -> None:
    print(f"| scene (10,000 nm^2, {intervals} x 4) | natural NLP/BVP - 1 | paper NLP/BVP - 1 | BVP gap natural/paper - 1 "
          f"| paper: lambda(edge)/lambda0 - 1 | paper: lam_e/lambda0 - 1 |")
    print("|---|---|---|---|---|---|")
    for name, flat in SCENES.items():
        out, bvps = {}, {}
        for edge in ("natural", "paper"):
            sc = Scene(cfgmod.resolve({}, dict(flat, **{"coat.area": 10000.0, "mesh.intervals": intervals,
                                                       "membrane.edge_condition": edge})))
            sol = SceneSolver(sc).solve(sc)
            dim = sc.dimensionless()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                bvps[edge] = solve_shape_bvp(dim, guess_from_solution(sol), edge=edge, tol=1e-9)
            out[edge] = (sol, dim)
        (sn, dim), (sp, _) = out["natural"], out["paper"]
        rel = lambda s, e: s.tip_curvature / bvps[e].tip_curvature - 1
        print(f"| {name} | {rel(sn, 'natural'):+.1e} | {rel(sp, 'paper'):+.1e} | "
              f"{bvps['natural'].tip_curvature / bvps['paper'].tip_curvature - 1:+.1e} | "
              f"{sp.tension[-1] / dim.lam0 - 1:+.1e} | {sp.lam_edge / dim.lam0 - 1:+.1e} |")


def cost(config: str) -> None:
    calls = {"n": 0}
    orig = ipopt_mod.Ipopt.solve

    def counted(self, *a, **k):
        calls["n"] += 1
        return orig(self, *a, **k)
    ipopt_mod.Ipopt.solve = counted
    try:
        for edge in ("natural", "paper"):
            calls["n"] = 0
            t0 = time.perf_counter()
            run = casmem.scan(f"configs/{config}.yaml", set={"membrane.edge_condition": edge})
            wall = time.perf_counter() - t0
            eqs = [e for e in run.equilibria if e.success]
            lam0 = float(run.config["membrane"]["tension"])
            worst = max(abs(e.node_tension_pN_per_nm[-1] / lam0 - 1) for e in eqs)
            it = sum(int(r["iterations"]) for r in run.rows if str(r["iterations"]).lstrip("-").isdigit())
            print(f"| {config} | {edge} | {len(run.rows)} | {calls['n'] / len(run.rows):.2f} | {it} | {wall:.1f} | "
                  f"{worst:.1e} |")
    finally:
        ipopt_mod.Ipopt.solve = orig


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--intervals", type=int, default=240)
    ap.add_argument("--scans", nargs="*", default=["coat-growth-low-tension", "coat-growth-intermediate-tension"])
    args = ap.parse_args(argv)
    agreement(args.intervals)
    if args.scans:
        print()
        print("| scan (120 x 4) | edge | steps | NLP solves per step | IPOPT iterations | wall s | max abs(lambda(edge)/lambda0 - 1) |")
        print("|---|---|---|---|---|---|---|")
        for c in args.scans:
            cost(c)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
