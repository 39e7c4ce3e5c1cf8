"""Transition lines of the spontaneous-curvature model's (v, c0) plane (Seifert, Berndl & Lipowsky,
Phys. Rev. A 44, 1182 (1991)) that the sweeps of scripts/vesicle_phase_diagram.py only bracket or
miss (docs/vesicles.md, "SBL 1991 against the energy minimizer"):

    nice python3 scripts/vesicle_sbl_lines.py [--out DIR] [--only c1,sto]

- **C1^pear**, where the up-down symmetric prolate-1 loses its stability to the pear: prolate-1
  walked down in v from 0.99 (steps of 0.01) to its first saddle, then located by
  casmem.solvers.vesicle_stability.stability_loss (Brent on the KKT matrix's eigenvalue nearest
  zero, signed by det K); on two meshes (MESHES).
- **D^sto**, where a stomatocyte and the oblate of the same v and c0 have equal energy: the
  stomatocyte of c0 = 0 (from nested spheres) carried along a path of legs in c0 and v (STO_PATHS,
  warm steps of the scene solver) to the c0 wanted, walked in v (0.01) up to where it ends and down
  to a 2 nm neck; the oblate branch continued down in v from 0.99 (configs/vesicle-oblate.yaml);
  the crossing by Brent on e_sto(v) - e_obl(v), each a solve warm-started from its branch's nearest
  point. Also where the oblate itself loses its stability (stability_loss again: its mode is the
  stomatocyte's, up-down antisymmetric).

Writes OUT/lines.json ({line: [entries]}) and prints a table; vesicle_phase_diagram.py draws them.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import casmem  # noqa: E402
from casmem.result import Equilibrium  # noqa: E402
from casmem.solvers.scene_solver import SceneSolver  # noqa: E402
from casmem.solvers.vesicle import SADDLE_MESSAGE  # noqa: E402
from casmem.solvers.vesicle_stability import stability_loss  # noqa: E402

R0 = 100.0                      # nm; the configs' vesicle.area = 4 pi R0^2
V = "vesicle.reduced_volume"
C = "membrane.spontaneous_curvature"
C1_PEAR = (2.4, 2.7, 3.0, 3.3)
MESHES = (120, 240)             # C1^pear; D^sto on STO_MESHES (the sweep's 160 and a finer one)
STO_MESHES = (160, 240)
# how the c0 = 0 stomatocyte (nested spheres at the first v) reaches each c0: legs (key, value),
# c0 in SBL's units. Away from the nested spheres' own v: at c0 = -1 the stomatocyte at v = 0.64
# has a neck of 0.5 nm (L^sto is at v = 0.586), so c0 is lowered at v = 0.78 (neck 3.4 nm; at
# 0.72, 1.8 nm, where the walk in v fails within 0.005); at c0 > 0 the
# stomatocyte ends at ever lower v (v = 0.5 at c0 = 0.45, 0.36 at c0 = 1), so v is lowered first.
STO_PATHS = {
    -1.0: (0.64, [("c0", -0.5), ("v", 0.78), ("c0", -1.0)]),
    -0.5: (0.64, [("c0", -0.5)]),
    0.0: (0.60, []),
    0.5: (0.50, [("c0", 0.4), ("v", 0.45), ("c0", 0.5)]),
    1.0: (0.50, [("c0", 0.4), ("v", 0.45), ("c0", 0.5), ("v", 0.35), ("c0", 1.0)]),
}
NECK_STOP_NM = 2.0
STO_MAX_ITER = 200


def vesicle_scene(v, c0, shape, intervals, max_iter=None):
    """A vesicle at (v, c0); max_iter: IPOPT's per solve (the default 60 is too few for warm
    steps of a stomatocyte with a neck of a few nm)."""
    solver = {"error_every": 0} if max_iter is None else {"error_every": 0, "max_iter": max_iter}
    return casmem.scene({"geometry": "vesicle",
                         "vesicle": {"area": 4 * math.pi * R0 ** 2, "reduced_volume": v, "start_shape": shape},
                         "membrane": {"bending_rigidity": 320.0, "spontaneous_curvature": c0 / (2 * R0)},
                         "mesh": {"intervals": intervals}, "solver": solver})


def row_of(scene, sol):
    return Equilibrium.from_solution(scene, sol).row()


def asymmetry(row):
    """|h1/h2 - 1| of the two pole curvatures (0: up-down symmetric)."""
    h1, h2 = (float(x) for x in row["pole_curvatures_per_nm"].split())
    return abs(h1 / h2 - 1.0)


# ============================================================================ C1^pear
def c1_pear(c0, intervals):
    """prolate-1 from v = 0.99 to its loss of stability (stability_loss): a dict of the numbers."""
    t0 = time.perf_counter()
    sc = vesicle_scene(0.99, c0, "prolate", intervals)
    warm = casmem.solve(sc.cfg)
    if not warm.success:
        raise RuntimeError(f"c0 = {c0}: prolate at v = 0.99: {warm.message}")
    L = stability_loss(sc, V, warm.solution, -0.01, 0.6)
    row = row_of(sc.with_value(V, L.value), L.solution)
    return {"c0": c0, "intervals": intervals, "v": L.value, "e": row["energy_reduced"],
            "bracket": list(L.bracket), "eigenvalue": L.mode.eigenvalue, "antisymmetry": L.mode.antisymmetry,
            "solves": L.solves, "seconds": time.perf_counter() - t0}


# ============================================================================ D^sto
class Branch:
    """Solutions of one branch at one c0 ({v: (scene, solution, row)}), solved anew at any v
    warm-started from the nearest one (a saddle, a converged equilibrium the solver refuses, is
    kept: the oblate's energy is needed a little past its loss of stability)."""

    def __init__(self, scene):
        self.scene, self.solver, self.at = scene, SceneSolver(scene), {}

    def add(self, v, sol):
        sc = self.scene.with_value(V, v)
        self.at[v] = (sc, sol, row_of(sc, sol))
        return self.at[v][2]

    def solve(self, v, saddles=False):
        if v in self.at:
            return self.at[v][2]
        near = self.at[min(self.at, key=lambda u: abs(u - v))][1]
        sol = self.solver.solve(self.scene.with_value(V, v), near)
        if not sol.converged:
            if not (saddles and sol.message.startswith(SADDLE_MESSAGE)):
                return None
            sol = replace(sol, status="ok")     # a converged equilibrium: its row has its energy
        return self.add(v, sol)

    def energy(self, v, saddles=False):
        r = self.solve(v, saddles)
        return math.nan if r is None else r["energy_reduced"]


def carried(scene, key, warm, start, stop, step):
    """warm's branch (at key = start, a stomatocyte) carried to key = stop by warm steps of `step`,
    halved where a step fails or lands on an up-down symmetric shape (the oblate; down to
    step / 16): the last solution."""
    solver, t, h = SceneSolver(scene), start, math.copysign(step, stop - start)
    while t != stop:
        u = stop if abs(stop - t) <= abs(h) * (1 + 1e-9) else t + h
        sc = scene.with_value(key, u)
        sol = solver.solve(sc, warm)
        if sol.converged and asymmetry(row_of(sc, sol)) > 1e-4:
            t, warm = u, sol
        elif abs(h) > step / 16:
            h /= 2
        else:
            raise RuntimeError(f"{key} = {u:.6g}: {sol.message}")
    return warm


def stomatocyte_start(c0, intervals):
    """(v, solution): the c0 = 0 stomatocyte from nested spheres, carried along STO_PATHS[c0]'s
    legs in c0 and v."""
    v, legs = STO_PATHS[c0]
    sc = vesicle_scene(v, 0.0, "stomatocyte", intervals, STO_MAX_ITER)
    eq = casmem.solve(sc.cfg)
    if not eq.success:
        raise RuntimeError(f"stomatocyte at v = {v}, c0 = 0: {eq.message}")
    sol, c = eq.solution, 0.0
    for what, to in legs:
        sc = vesicle_scene(v, c, "stomatocyte", intervals, STO_MAX_ITER)
        if what == "c0":
            sol, c = carried(sc, C, sol, c / (2 * R0), to / (2 * R0), 0.05 / (2 * R0)), to
        else:
            sol, v = carried(sc, V, sol, v, to, 0.01), to
    return v, sol


def stomatocyte(c0, intervals):
    """The stomatocyte branch at c0 (STO_PATHS), walked in v: a Branch and how each walk ended."""
    v, sol = stomatocyte_start(c0, intervals)
    b = Branch(vesicle_scene(v, c0, "stomatocyte", intervals, STO_MAX_ITER))
    b.add(v, sol)
    return b, {"up": walked(b, v, 0.01), "down": walked(b, v, -0.01)}


def walked(b, v, step, min_step=0.001):
    """Walk b from v in steps of `step` (halved, down to min_step, where a step fails or lands on
    the up-down symmetric oblate: near the end of the stomatocyte branch, its fold) until v leaves
    (0.2, 0.99) or a closing neck is below NECK_STOP_NM: how the walk ended."""
    why, neck = "range end", b.at[v][2].get("neck_radius_nm")
    neck = math.inf if neck is None or not math.isfinite(neck) else neck
    while 0.2 < v + step < 0.99:
        u = round(v + step, 10)
        r = b.solve(u)
        if r is not None and asymmetry(r) < 1e-4:
            b.at.pop(u)
            r, why = None, "up-down symmetric (the oblate)"
        elif r is None:
            why = "failed"
        if r is None:
            if abs(step) / 2 < min_step * (1 - 1e-9):
                return why
            step /= 2
            continue
        v = u
        nk = r.get("neck_radius_nm")
        nk = math.inf if nk is None or not math.isfinite(nk) else nk
        if nk < min(NECK_STOP_NM, neck):       # a closing neck (one that opens walks on)
            return f"neck below {NECK_STOP_NM:g} nm"
        neck = nk
    return why


def oblate(c0, intervals):
    """The oblate branch at c0 from v = 0.99 (the oblate spheroid), walked down in v (0.01) until
    a step fails or is a saddle (up-down symmetric rows only), as a Branch."""
    sc = vesicle_scene(0.99, c0, "oblate", intervals)
    eq = casmem.solve(sc.cfg)
    if not eq.success:
        raise RuntimeError(f"oblate at v = 0.99, c0 = {c0}: {eq.message}")
    b = Branch(sc)
    b.add(0.99, eq.solution)
    v = 0.99
    while v > 0.21:
        v = round(v - 0.01, 10)
        r = b.solve(v)
        if r is None or asymmetry(r) > 1e-6:
            b.at.pop(v, None)
            break
    return b


def d_sto(c0, intervals):
    """D^sto at c0 and where the oblate loses its stability: a dict."""
    from scipy.optimize import brentq
    t0 = time.perf_counter()
    sto, ends = stomatocyte(c0, intervals)
    obl = oblate(c0, intervals)
    out = {"c0": c0, "intervals": intervals, "stomatocyte range": [min(sto.at), max(sto.at)],
           "stomatocyte ends": ends,
           "oblate last stable": min(obl.at)}
    lo = min(obl.at)
    sc = obl.at[lo][0]
    try:
        L = stability_loss(sc, V, obl.at[lo][1], -0.002, 0.2)
        out.update({"oblate unstable v": L.value, "oblate unstable antisymmetry": L.mode.antisymmetry,
                    "oblate unstable e": row_of(sc.with_value(V, L.value), L.solution)["energy_reduced"]})
    except (ValueError, RuntimeError) as exc:
        out["oblate unstable"] = str(exc)
    def g(v):
        r = obl.solve(v, saddles=True)
        if r is None or asymmetry(r) > 1e-6:     # the oblate left for the stomatocyte
            return math.nan
        return sto.energy(v) - r["energy_reduced"]
    vs = sorted(sto.at)
    gs = [g(v) for v in vs]
    for (a, ga), (b, gb) in zip(zip(vs, gs), zip(vs[1:], gs[1:])):
        if ga * gb < 0:     # (False with a nan)
            v = brentq(g, a, b, xtol=1e-7)
            out.update({"v": v, "e": sto.energy(v), "neck_nm": sto.solve(v).get("neck_radius_nm"),
                        "oblate stable there": v >= out.get("oblate unstable v", 0.0)})
            break
    out["e_sto - e_obl"] = {f"{v:.4f}": x for v, x in zip(vs, gs) if math.isfinite(x)}
    out["seconds"] = time.perf_counter() - t0
    return out


# ============================================================================ main
def compute(out: Path, only=("c1", "sto"), log=print):
    """{line: [entries]} (OUT/lines.json, reused for the parts it has)."""
    path = out / "lines.json"
    have = json.loads(path.read_text()) if path.exists() else {}
    for part, line, cases, meshes, fn in (("c1", "C1^pear", C1_PEAR, MESHES, c1_pear),
                                          ("sto", "D^sto", STO_PATHS, STO_MESHES, d_sto)):
        if part not in only or line in have:
            continue
        have[line] = []
        for c0 in cases:
            for n in meshes:
                have[line].append(fn(c0, n))
                log(f"{line} c0 = {c0:g}, {n} intervals: " + json.dumps(have[line][-1]))
        path.write_text(json.dumps(have, indent=1))
    return have


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "vesicle-phase-diagram"))
    ap.add_argument("--only", default="c1,sto")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    lines = compute(out, tuple(a.only.split(",")))
    for name, ents in lines.items():
        print(f"\n{name}:")
        for x in ents:
            print("  " + ", ".join(f"{k} {v:.7g}" if isinstance(v, float) else f"{k} {v}" for k, v in x.items()
                                   if k != "e_sto - e_obl"))
    print(f"\n{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
