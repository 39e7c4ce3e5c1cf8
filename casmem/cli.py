"""Command line: casmem run | sweep | check | config."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .model import config as cfgmod


def _out_dir(cfg: dict, out):
    """--out, else output.dir, else results/<slug of the name>."""
    if out:
        return Path(out)
    d = cfg["output"]["dir"]
    return Path(d) if d else Path("results") / cfgmod.slug(cfg["name"])


def cmd_run(args) -> int:
    from .model.scene import scene_from_config
    scene = scene_from_config(args.config, args.set)      # ConfigError before any solve
    from .solvers.continuation import Continuation
    from .io.rundir import RunWriter
    from .io.plots import plot_run

    if scene.get("scan.trace") and getattr(args, "resume", False):
        raise cfgmod.ConfigError("--resume: a traced scan (scan.trace: true) cannot be resumed yet; "
                                 "drop --resume to trace it again")
    out = _out_dir(scene.cfg, args.out)
    structure = scene.structure()
    writer = RunWriter(out, scene, structure, resume=args.resume)   # ResumeError: exit 2
    if writer.notice:
        print(writer.notice, file=sys.stderr)
    if writer.already_finished:
        print(f"{scene.get('name')}: the run in {out} is already finished ({len(writer.records)} steps); "
              "nothing to do (drop --resume to run it again)")
        return 0
    t0 = time.perf_counter()
    if scene.get("scan.trace"):
        from .solvers.trace import Tracer
        cont = Tracer(scene, writer=writer, progress=not args.quiet)
    else:
        cont = Continuation(scene, writer=writer, progress=not args.quiet)
    status = "finished"
    try:
        cont.run()
    except KeyboardInterrupt:
        status = "interrupted"
        again = "trace it again" if scene.get("scan.trace") else "continue with --resume"
        print(f"\ninterrupted: every finished step is kept in {out}; {again}", file=sys.stderr)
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
        if f.get("kind") == "traced":
            print(f"  fold ({f['turn']} of {f['parameter']}): {f['value']:.8g}, H(0) "
                  f"{f['tip_curvature_per_nm']:.5g} 1/nm, E {f['energy_total_kBT']:.6g} kBT")
            continue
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


def cmd_sweep(args) -> int:
    from .sweeps.runner import run_sweep, main_summary
    ov = list(args.set)
    if args.workers is not None:
        ov.append(f"sweep.workers={args.workers}")
    if args.backend is not None:
        ov.append(f"sweep.backend={args.backend}")
    cfg = cfgmod.load_config(args.config, ov)             # ConfigError before any solve
    out = _out_dir(cfg, args.out)
    res = run_sweep(cfg, out, retry_failed=args.retry_failed, plots=not args.no_plots)
    print(main_summary(res))
    return 0 if res.status == "finished" else 130


def cmd_check(args) -> int:
    from .verify.check import main_check
    return main_check(args)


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
    r.add_argument("--resume", action="store_true",
                   help="continue the run in the output directory from its last finished step "
                        "(same config and --set; a finished run is left as it is)")
    r.set_defaults(func=cmd_run)
    w = sub.add_parser("sweep", help="phase diagram: the config's scan on a (tension, C0) grid, in parallel")
    w.add_argument("config")
    w.add_argument("--out", help="sweep directory (default: output.dir or results/<name>)")
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key, e.g. --set sweep.tension.steps=4 (repeatable)")
    w.add_argument("--workers", type=int, help="parallel cases (default: sweep.workers)")
    w.add_argument("--backend", help="joblib backend: loky, multiprocessing, threading, dask, sequential")
    w.add_argument("--retry-failed", action="store_true", help="recompute cases recorded as failed")
    w.add_argument("--no-plots", action="store_true", help="skip phase_diagram.png and cusp.png")
    w.set_defaults(func=cmd_sweep)
    k = sub.add_parser("check", help="check solutions against the shape equations (solve_bvp), "
                       "or an external meridian (--external r,z CSV) against casmem")
    k.add_argument("target", metavar="RUN_DIR_OR_CONFIG")
    k.add_argument("--steps", help="steps to check, e.g. 0,10,20 (default: up to 12, else ~10 evenly spaced)")
    k.add_argument("--every", type=int, help="check every Nth step (and the last)")
    k.add_argument("--edge", choices=("natural", "paper", "both"), default="natural",
                   help="BVP edge condition: natural (casmem's, default), paper (lambda = lambda0), both (adds the gap)")
    k.add_argument("--out", help="check.csv path or directory (default: the run directory, or next to --external)")
    k.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key (config only)")
    k.add_argument("--external", metavar="CSV", help="an external meridian: r_nm,z_nm from the pole to the edge (or reverse)")
    k.add_argument("--at", type=float, help="with --external and a scanning config: the scan value to compare at")
    k.add_argument("--noise", type=float, help="with --external: the data's noise in nm (default: estimated)")
    k.add_argument("--bvp-tol", type=float, default=1e-8, help="solve_bvp tolerance (default 1e-8)")
    k.add_argument("--bvp-max-nodes", type=int, default=50000, help="solve_bvp max_nodes (default 50000)")
    k.add_argument("--quiet", action="store_true", help="only the summary line")
    k.set_defaults(func=cmd_check)
    c = sub.add_parser("config", help="print the commented default config")
    c.set_defaults(func=cmd_config)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except cfgmod.ConfigError as exc:
        print(f"casmem: config error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # before or after the scan loop (which handles its own)
        print("\ncasmem: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
