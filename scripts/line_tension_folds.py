"""How a line tension at the coat edge shifts the paper's snapthrough: the two folds of the traced
coat-area S-curve (configs/snapthrough-trace.yaml, lambda0 = 0.02 pN/nm, C0 = 0.02 1/nm) at
each coat.line_tension tau, i.e. the fold curve in (tau, coat area) sampled by traces, and the
largest barrier across the bistable range.

    python3 scripts/line_tension_folds.py [--tau 0 0.5 1 ...] [--config PATH] [--start NM2] [--figure PNG]
    python3 scripts/line_tension_folds.py --continued [--stop PN] [--seed-tau PN] [--set key=value ...] [--tau ...]

Each tau is one `casmem.scan` of the config with `coat.line_tension: tau` (scan.method: trace):
its traced folds (run.folds, kind "traced": the open bud's, a maximum of the coat area, and the
closed bud's, a minimum). Where the trace finds no fold the bud closes smoothly (no
snapthrough). The line tension moves the folds to smaller coats, so the scan starts at --start
(default 3,000 nm^2, below every closed fold here; the shipped config starts at 10,000): a
closed fold below scan.start would be traced, but the barrier only counts where the open branch
was computed. This samples the fold curve point by point.

--continued: the fold curve continued in (tau, coat area) instead (casmem.fold_curve with
parameter coat.line_tension, seeded by one trace at --seed-tau, default the config's tau): both
folds up to --stop pN and the cusp (the smallest tau with a snapthrough) when it lies at tau >= 0;
--tau then lists the folds at those tau, each located on the curve (FoldContinuation.at_value),
beside the traced folds of the sampling mode when --check is given.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casmem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TAUS = (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0)


def folds_at(config, tau: float, start: float, extra: dict = None) -> dict:
    run = casmem.scan(str(config), set=dict(extra or {}, **{"coat.line_tension": tau, "scan.start": start,
                                                            "scan.steps": 140}))
    traced = {f.turn: f for f in run.folds if f.kind == "traced"}
    barriers = [b.get("barrier_total_kBT") for b in run.barriers if b.get("barrier_total_kBT") is not None]
    return {"tau": tau, "open": traced.get("maximum"), "closed": traced.get("minimum"),
            "barrier_max": max(barriers) if barriers else None, "status": run.status,
            "message": run.message, "steps": len(run.rows)}


def on_curve(curve, side: str, tau: float):
    """The curve's fold of one side at tau: the point itself, or located between the two
    points that bracket tau (the corrector of the continuation; None outside the curve)."""
    from casmem.model.scene import Scene
    from casmem.solvers.foldcurve import FoldContinuation, FoldPoint
    from casmem.solvers.core.held import CONTROLS
    pts = sorted(curve.side(side), key=lambda p: p.line_tension_pN)
    for p in pts:
        if abs(p.line_tension_pN - tau) < 1e-9:
            return p.coat_area_nm2, p.tip_curvature_per_nm
    for a, b in zip(pts, pts[1:]):
        if a.line_tension_pN < tau < b.line_tension_pN and a.held == b.held:
            ctl = next(k for k, v in CONTROLS.items() if v == a.held)
            fc = FoldContinuation(Scene(curve.config), ctl, parameter="coat.line_tension")
            R0 = fc.R0
            fp = [FoldPoint(q.line_tension_pN, q.coat_area_nm2, q.held_displacement_nm / R0, ctl, q.solution,
                            q.stiffness, fc.held_at(q.line_tension_pN).dF_dv(q.coat_area_nm2, q.solution,
                                                                             q.held_displacement_nm / R0, ctl)[0])
                  for q in (a, b)]
            r = fc.at_value(fp[0], fp[1], tau)
            return None if r is None else (r.value, r.solution.tip_curvature / R0)
    return None


def continued(args):
    t0 = time.perf_counter()
    overrides = dict(casmem_set(args.set), **({} if args.seed_tau is None else {"coat.line_tension": args.seed_tau}))
    curve = casmem.fold_curve(args.config, set=overrides, parameter="coat.line_tension", stop=args.stop,
                              log=lambda s: print("  " + s, flush=True))
    secs = time.perf_counter() - t0
    print(f"\n{curve.status}: {curve.message} ({len(curve.points)} points, {curve.solves} solves, {secs:.1f} s)")
    c = curve.cusp
    if c is not None:
        print(f"cusp: tau_c {c.line_tension_pN:.9g} pN, coat area {c.coat_area_nm2:.6f} nm^2, H(0) "
              f"{c.tip_curvature_per_nm:.6f} 1/nm (lambda0 {c.tension_pN_per_nm:g} pN/nm)")
    print("\n| tau (pN) | open fold: coat area (nm^2) | closed fold: coat area (nm^2) | bistable range (nm^2) |"
          + (" traced open | traced closed | rel. differences |" if args.check else ""))
    print("|---|---|---|---|" + ("---|---|---|" if args.check else ""))
    for tau in args.tau:
        o, cl = on_curve(curve, "open", tau), on_curve(curve, "closed", tau)
        cell = lambda r: "-" if r is None else f"{r[0]:,.3f}"          # noqa: E731
        rng = "-" if o is None or cl is None else f"{o[0] - cl[0]:,.1f}"
        row = f"| {tau:g} | {cell(o)} | {cell(cl)} | {rng} |"
        if args.check:
            r = folds_at(args.config, tau, args.start, dict(casmem_set(args.set)))
            to, tc = r["open"], r["closed"]
            rel = [(f"{a[0] / t.value - 1:.1e}" + ("" if t.method == "stiffness root" else f" ({t.method})"))
                   if a is not None and t is not None else "-" for a, t in ((o, to), (cl, tc))]
            row += f" {'-' if to is None else f'{to.value:,.3f}'} | {'-' if tc is None else f'{tc.value:,.3f}'} | " \
                   f"{', '.join(rel)} |"
        print(row, flush=True)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")
    return curve


def casmem_set(items) -> dict:
    from casmem.model.config import parse_override
    return dict(parse_override(s) for s in items or [])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tau", type=float, nargs="*", default=list(TAUS), help="line tensions (pN)")
    ap.add_argument("--config", default=str(ROOT / "configs" / "snapthrough-trace.yaml"))
    ap.add_argument("--start", type=float, default=3000.0, help="scan.start (nm^2)")
    ap.add_argument("--figure", default=None)
    ap.add_argument("--continued", action="store_true", help="continue the fold curve in (tau, coat area)")
    ap.add_argument("--stop", type=float, default=None, help="--continued: the largest tau (pN; default 5)")
    ap.add_argument("--seed-tau", type=float, default=None, help="--continued: the seed trace's tau (pN)")
    ap.add_argument("--check", action="store_true", help="--continued: also trace each --tau (independent folds)")
    ap.add_argument("--set", nargs="*", default=[], help="config overrides key=value (e.g. membrane.tension=0.012)")
    args = ap.parse_args()
    if args.continued:
        continued(args)
        return
    rows = []
    print("| tau (pN) | open fold: coat area (nm^2) | closed fold: coat area (nm^2) | bistable range (nm^2) "
          "| H(0) at the open fold (1/nm) | largest barrier E(unstable) - E(open) (kBT) | trace |")
    print("|---|---|---|---|---|---|---|")
    for tau in args.tau:
        r = folds_at(args.config, tau, args.start)
        rows.append(r)
        o, c = r["open"], r["closed"]
        rng = o.value - c.value if o is not None and c is not None else None
        cell = lambda v, f="{:.1f}": "-" if v is None else f.format(v)
        print(f"| {tau:g} | {cell(o and o.value)} | {cell(c and c.value)} | {cell(rng)} | "
              f"{cell(o and o.tip_curvature_per_nm, '{:.6f}')} | {cell(r['barrier_max'], '{:.3f}')} | "
              f"{r['status']}: {r['message']} |", flush=True)
    if args.figure:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for side, color, lab in (("open", "tab:blue", "open bud's fold (maximum of the coat area)"),
                                 ("closed", "tab:green", "closed bud's fold (minimum)")):
            pts = [(r["tau"], r[side].value) for r in rows if r[side] is not None]
            if pts:
                ax.plot(*zip(*pts), "o-", color=color, label=lab)
        ax.set_xlabel(r"line tension at the coat edge $\tau$ (pN)")
        ax.set_ylabel(r"coat area at the fold (nm$^2$)")
        ax.set_title("snapthrough folds against the line tension (lambda0 0.02 pN/nm, C0 0.02 1/nm)", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.figure, dpi=120)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
