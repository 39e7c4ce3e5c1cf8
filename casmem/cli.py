"""Command line: casmem run | config."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import config as cfgmod


def _out_dir(scene, out):
    if out:
        return Path(out)
    d = scene.get("output.dir")
    return Path(d) if d else Path("results") / cfgmod.slug(scene.get("name"))


def cmd_run(args) -> int:
    from .scene import scene_from_config
    scene = scene_from_config(args.config, args.set)      # ConfigError before any solve
    from .continuation import Continuation
    from .outputs import RunWriter
    from .plots import plot_run

    out = _out_dir(scene, args.out)
    structure = scene.structure()
    writer = RunWriter(out, scene, structure)
    t0 = time.perf_counter()
    cont = Continuation(scene, writer=writer, progress=not args.quiet)
    status = "finished"
    try:
        cont.run()
    except KeyboardInterrupt:
        status = "interrupted"
        print("\ninterrupted: every finished step is kept in", out, file=sys.stderr)
    wall = time.perf_counter() - t0
    if cont.stopped_by:
        writer.events.append(f"stopped: {cont.stopped_by}")
    writer.flush(final=True, status=status)
    plots = plot_run(out) if not args.no_plots else []
    n_ok = sum(1 for s in cont.steps if s.solution.converged)
    n = len(cont.steps)
    solve = sum(s.solution.seconds for s in cont.steps)
    print(f"{scene.get('name')}: {n_ok}/{n} solutions converged in {wall:.2f} s "
          f"(IPOPT {solve:.2f} s) -> {out}")
    for f in cont.folds:
        print(f"  fold: {f['parameter']} between {f['value_last_on_branch']:.6g} and "
              f"{f['value_first_after_jump']:.6g}; H(0) {f['tip_curvature_before_per_nm']:.5g} -> "
              f"{f['tip_curvature_after_per_nm']:.5g} 1/nm (row flagged 'jump')")
    if cont.stopped_by:
        print(f"  stopped: {cont.stopped_by}")
    for s in cont.steps:
        if not s.solution.converged:
            print(f"  failed at {s.value}: {s.solution.message}")
    if plots:
        print("  plots: " + ", ".join(p.name for p in plots))
    return 0 if status == "finished" else 130


def cmd_config(args) -> int:
    sys.stdout.write(cfgmod.default_yaml())
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="casmem", description="Equilibrium shapes of coated membrane buds "
                                 "by energy minimization (CasADi + IPOPT).")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="solve a scene (and its scan) from a YAML config")
    r.add_argument("config")
    r.add_argument("--out", help="output directory (default: output.dir or results/<name>)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set membrane.tension=0.2 (repeatable)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--no-plots", action="store_true", help="skip the plots")
    r.set_defaults(func=cmd_run)
    c = sub.add_parser("config", help="print the commented default config")
    c.set_defaults(func=cmd_config)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except cfgmod.ConfigError as exc:
        print(f"casmem: config error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
