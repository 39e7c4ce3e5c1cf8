"""Plots of a sweep: the (lambda0, C0) phase diagram with Ves = 1, and the cusp surface. Line
styles as in casmem.io.plots (dotted: references, here the Ves lines)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np

from ..model.config import flatten
from ..model.physics import c0_at_ves
from ..io.plots import (OK_STATUS, REFERENCE, SEPARATOR, TENSION, PlotList, colormap, column, describe,
                        failure, number, quiet, read_summary, save, subplots, title)

STYLE = {  # the paper's colours (Fig. 5): blue closed, green snapthrough, red open
    "closed": dict(color="tab:blue", marker="o"),
    "snapthrough": dict(color="tab:green", marker="s"),
    "open": dict(color="tab:red", marker="^"),
    "failed": dict(color="0.5", marker="x"),
}


def tension(rec: dict) -> float:
    """A sweep record's (or a summary row's) edge tension lambda0 (pN/nm)."""
    return float(rec[TENSION])


def plot_sweep(out, cfg: dict, recs: list, cusps: Optional[list] = None, log=None) -> PlotList:
    """phase_diagram.png (with the computed bistable band when fold-curve rows are given, or
    found in OUT/cusps.json) and cusp.png. A figure that fails is listed in `.failed` (and
    sent to `log`), the other is still drawn; an OSError (a write that failed) is raised."""
    out = Path(out)
    if not recs:
        return PlotList()
    if cusps is None:
        from .cusps import load_cusps
        cusps = load_cusps(out)
    sub = sweep_subtitle(cfg, recs)
    return _drawn((("phase_diagram.png", phase_diagram), ("cusp.png", cusp)), (out, cfg, recs, sub, cusps), log)


def _drawn(figures, args: tuple, log) -> "PlotList":
    """Each (name, draw) of figures drawn with args; the paths made, a failure noted (OSError
    raised: a full disk is the sweep's to report)."""
    made = PlotList()
    for name, draw in figures:
        try:
            with quiet():
                p = draw(*args)
        except OSError:
            raise
        except Exception as exc:      # the sweep's tables are written: a figure's failure is only noted
            made.failed.append(failure(name, exc))
            if log is not None:
                log(f"casmem sweep: plot failed: {made.failed[-1]}")
            continue
        if p is not None:
            made.append(p)
    return made


def sweep_subtitle(cfg: dict, recs: list) -> str:
    """What every case shares, as the cases ran: k (k_coat, p when they differ from k and 0),
    the patch radii, how far the scan went, the C0 scaling and the neck stop."""
    parts = [describe(cfg, "membrane.bending_rigidity", [r["bending_rigidity_pN_nm"] for r in recs])]
    if cfg["coat"]["bending_rigidity"] not in (None, cfg["membrane"]["bending_rigidity"]):
        parts.append(describe(cfg, "coat.bending_rigidity", [cfg["coat"]["bending_rigidity"]]))
    if cfg["membrane"]["pressure"]:
        parts.append(describe(cfg, "membrane.pressure", [cfg["membrane"]["pressure"]]))
    radii = sorted({r["patch_radius_nm"] for r in recs})
    parts.append(describe(cfg, "membrane.patch_radius", radii, note=""))
    scan = cfg["scan"]
    if scan["parameter"]:
        stops = sorted({r["scan"]["stop"] for r in recs})
        parts.append(describe(cfg, scan["parameter"], stops, note="by case").replace(" = ", " scanned up to ", 1))
    if cfg["sweep"]["scale_with_c0"]:
        parts.append(f"sizes scaled by $C_\\mathrm{{ref}}/C_0$ for $C_0 \\neq 0$ ($C_\\mathrm{{ref}}$ = "
                     f"{number(cfg['coat']['spontaneous_curvature'])} 1/nm)")
    neck = (scan.get("stop_when") or {}).get("neck_radius_below")
    if neck:
        parts.append(f"stop at a {number(neck)} nm neck")
    return SEPARATOR.join(parts)


def bistable_band(ax, k: float, cusps: list) -> None:
    """The computed bistable region: at each C0 with a fold curve, lambda0 from the cusp to the
    open boundary; between them the band follows the interpolated Ves of both edges (under the
    sweep's scaling Ves is the only group that moves them, docs/foldcurve.md)."""
    from ..sweeps.cusps import band
    rows = band(cusps or [])
    if not rows:
        return
    c0, lc, lo, vc, vo = (np.array(v) for v in zip(*rows))
    if len(c0) > 1:
        cc = np.linspace(c0.min(), c0.max(), 200)
        ves_c, ves_o = np.interp(cc, c0, vc), np.interp(cc, c0, vo)
        # lambda0 = k (C0 / (2 Ves))^2
        ax.fill_betweenx(cc, k * (cc / (2 * ves_c)) ** 2, k * (cc / (2 * ves_o)) ** 2, color="tab:green",
                         alpha=0.2, lw=0, label=f"bistable (fold curves): {vo.min():.3f} < Ves < {vc.max():.3f}")
    ax.hlines(c0, lc, lo, color="tab:green", lw=3, alpha=0.6, label=None if len(c0) > 1 else "bistable (fold curve)")
    ax.plot(lc, c0, "k>", ms=6, mfc="tab:green", label="cusp (the folds meet)", zorder=4)
    ax.plot(lo, c0, "k<", ms=6, mfc="w", label="open fold at the last coat area", zorder=4)


def log_decades(axis) -> None:
    """A log axis labelled at every decade, with minor ticks between (some labelled, 2 and 5,
    when the axis spans two decades or less)."""
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator
    axis.set_major_locator(LogLocator(base=10.0, numticks=100))
    axis.set_major_formatter(LogFormatterSciNotation(base=10.0))
    axis.set_minor_locator(LogLocator(base=10.0, subs=np.arange(2, 10), numticks=100))
    axis.set_minor_formatter(LogFormatterSciNotation(base=10.0, labelOnlyBase=False, minor_thresholds=(2, 0.5)))


def phase_diagram(out: Path, cfg: dict, recs: list, sub: str, cusps: Optional[list] = None) -> Path:
    k = cfg["membrane"]["bending_rigidity"]
    fig, ax = subplots(figsize=(8.0, 4.8), layout="constrained")
    bistable_band(ax, k, cusps)
    for cls, st in STYLE.items():
        sel = [r for r in recs if r["classification"] == cls]
        if sel:
            ax.scatter([tension(r) for r in sel], [r["spontaneous_curvature_per_nm"] for r in sel],
                       s=55, label=f"{cls} ({len(sel)})", zorder=3, **st)
    t = np.array([tension(r) for r in recs])
    lam = np.geomspace(t.min() / 1.5, t.max() * 1.5, 200)
    ref = {k_: v for k_, v in REFERENCE.items() if k_ != "lw"}
    for ves, lw, lab in ((1.0, 1.6, "Ves = 1 (reference)"), (0.5, 0.9, "Ves = 0.5, 2 (reference)"), (2.0, 0.9, None)):
        ax.plot(lam, c0_at_ves(ves, k, lam), **dict(ref, color="k" if ves == 1 else ref["color"]), lw=lw, label=lab)
    c = np.array([r["spontaneous_curvature_per_nm"] for r in recs])
    pad = 0.06 * max(c.max() - c.min(), 1e-3)
    ax.set_xscale("log")
    log_decades(ax.xaxis)
    ax.set_xlim(lam[0], lam[-1])
    ax.set_ylim(c.min() - pad, c.max() + pad)
    ax.set_xlabel(r"edge tension $\lambda_0$ (pN/nm)")
    ax.set_ylabel(r"coat spontaneous curvature $C_0$ (1/nm)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    head = title(fig, cfg.get("name", ""), "final shape of each coat-growth case"
                 + (" and the bistable region computed from the fold curves" if bistable_rows(cusps) else ""), sub)
    return save(fig, out / "phase_diagram.png", head, sub)


def bistable_rows(cusps) -> list:
    from ..sweeps.cusps import band
    return band(cusps or []) or []


def cusp(out: Path, cfg: dict, recs: list, sub: str, cusps: Optional[list] = None):
    """H(0)/C0 over (coat area, lambda0), one panel per nonzero C0: each case a line at its own
    tension, coloured by H(0)/C0 along its converged coat areas (nothing between the sampled
    tensions); folds marked, and the computed fold curve with its cusp where sweep.fold_curves
    gave one."""
    curves = {r["spontaneous_curvature_per_nm"]: r.get("curve") for r in cusps or [] if r.get("curve")}
    sel = [r for r in recs if r["spontaneous_curvature_per_nm"] != 0.0 and r["scan"]["parameter"] == "coat.area"]
    if not sel:
        return None
    c0s = sorted({r["spontaneous_curvature_per_nm"] for r in sel})
    n = len(c0s)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axes = subplots(nrow, ncol, figsize=(4.3 * ncol + 0.6, 3.6 * nrow), squeeze=False, layout="constrained")
    panels = [_cusp_panel(out, sel, c0) for c0 in c0s]
    vmax = 1.0                 # one colour scale for all panels
    for _, cases in panels:
        for _, _, h in cases:
            if np.isfinite(h).any():
                vmax = max(vmax, float(np.nanmax(h)))
    from matplotlib.colors import Normalize
    norm, cmap = Normalize(0.0, vmax), colormap("viridis")
    for ax, (c0, cases) in zip(axes.flat, panels):
        _draw_cases(ax, cases, norm, cmap)
        _mark_cases(ax, [r for r, _, _ in cases])
        _draw_fold_curve(ax, curves.get(c0))
        _label_cusp_panel(ax, c0, [tension(r) for r, _, _ in cases])
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    from matplotlib.cm import ScalarMappable
    cb = fig.colorbar(ScalarMappable(norm, cmap), ax=axes.ravel().tolist(), shrink=0.8)
    cb.set_label("H(0) / C0 (tip curvature)")
    head = title(fig, cfg.get("name", ""), "cusp surface, H(0)/C0 over coat area at each sampled tension "
                 "(white star: fold; black bar: neck closed; a line ends where its scan stopped"
                 + ("; computed fold curves: closed-fold side white, open-fold side black; triangle: cusp)"
                    if curves else ")"), sub)
    return save(fig, out / "cusp.png", head, sub)


def _cusp_panel(out: Path, sel: list, c0: float):
    """(c0, [(case, coat areas, H(0)/C0) of its converged rows, by tension]); a case whose summary
    cannot be read has empty arrays."""
    rs = sorted((r for r in sel if r["spontaneous_curvature_per_nm"] == c0), key=tension)
    cases = []
    for r in rs:
        a = h = np.array([])
        try:
            rows = read_summary(out / r["run_dir"])
        except OSError:
            rows = []
        ok = np.array([row["status"] in OK_STATUS for row in rows], bool)
        if ok.any():
            a, h = column(rows, "coat_area_nm2")[ok], column(rows, "tip_curvature_per_nm")[ok] / c0
        cases.append((r, a, h))
    return c0, cases


def _draw_cases(ax, cases, norm, cmap) -> None:
    """Each case at its tension: segments between consecutive converged rows, coloured by their
    mean H(0)/C0, no segment across a jump."""
    from matplotlib.collections import LineCollection
    for r, a, h in cases:
        if a.size == 0:
            continue
        t = tension(r)
        ok = np.isfinite(a) & np.isfinite(h)
        seg, val = [], []
        for i in range(len(a) - 1):
            if ok[i] and ok[i + 1] and not _jumped(r, a[i], a[i + 1]):
                seg.append([(a[i], t), (a[i + 1], t)])
                val.append(0.5 * (h[i] + h[i + 1]))
        if seg:
            ax.add_collection(LineCollection(seg, colors=cmap(norm(np.array(val))), linewidths=5,
                                             capstyle="projecting"))      # overlapping: no seams
        if ok.sum() == 1 or not seg:
            ax.scatter(a[ok], np.full(ok.sum(), t), c=cmap(norm(h[ok])), s=16, marker="s")
    ax.autoscale_view()


def _jumped(rec: dict, a0: float, a1: float) -> bool:
    """A bracketed or traced jump of this case between coat areas a0 and a1."""
    for f in rec.get("folds", []):
        after = f.get("value_first_after_jump")
        if after is not None and min(a0, a1) < after <= max(a0, a1) + 1e-9 * abs(after):
            return True
    return False


def _mark_cases(ax, rs: list) -> None:
    """Each case's significant folds (white stars) and, for a closed neck, its final coat area."""
    for r in rs:
        for f in r.get("folds", []):
            if f.get("significant"):       # a traced fold's value is the fold itself
                v = f["value"] if f.get("kind") == "traced" else f["value_last_on_branch"]
                ax.plot(v, tension(r), "w*", ms=9, mec="k", mew=0.5, zorder=4)
        fin = r.get("final") or {}
        if r["classification"] in ("closed", "snapthrough") and fin.get("coat_area_nm2"):
            ax.plot(fin["coat_area_nm2"], tension(r), "k|", ms=10, mew=1.5, zorder=4)


def _draw_fold_curve(ax, curve: Optional[dict]) -> None:
    """The computed fold curve (closed-fold side white, open-fold side black, both solid: they
    are curves of folds, not branches) and its cusp, if any."""
    if not curve:
        return
    for side, color in (("closed", "w"), ("open", "k")):
        pts = [q for q in curve["points"] if q["side"] == side]
        if pts:
            ax.plot([q["coat_area_nm2"] for q in pts], [q["tension_pN_per_nm"] for q in pts], "-", color=color,
                    lw=1.2, zorder=3)
    if curve.get("cusp"):
        ax.plot(curve["cusp"]["coat_area_nm2"], curve["cusp"]["tension_pN_per_nm"], "w>", ms=7, mec="k", zorder=4)


def _label_cusp_panel(ax, c0: float, tensions: list) -> None:
    from matplotlib.ticker import FuncFormatter
    ax.set_yscale("log")
    t = np.array([v for v in tensions if v > 0])
    if t.size:
        ax.set_ylim(t.min() / 10 ** 0.25, t.max() * 10 ** 0.25)
    log_decades(ax.yaxis)
    ax.set_title(f"C0 = {c0:.4g} 1/nm", fontsize=9)
    ax.set_xlabel("coat area (nm$^2$)", fontsize=8)
    ax.set_ylabel(r"$\lambda_0$ (pN/nm)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:,.0f}"))


# ------------------------------------------------------------------ a vesicle sweep's (v, c0) plane
BRANCH_COLORS = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:pink",
                 "tab:olive", "tab:cyan")
PAIR_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def plot_vesicle_sweep(out, cfg: dict, recs: list, lines: list, fold_rows: list, rows_of, log=None) -> PlotList:
    """A vesicle sweep's figures: phase_diagram.png (the (v, c0) plane with the transition lines,
    the fold lines, the traced folds of the cases and the limit lines L^pear, L^sto; when c0 is a
    sweep axis) and branches.png (e against v at each axis value, one colour per branch).
    `rows_of(record)`: a case's summary rows. A figure that fails is listed in `.failed`."""
    out = Path(out)
    if not recs:
        return PlotList()
    from ..sweeps.vesicle_lines import first_branch
    runs = [(r, rows_of(r)) for r in recs]
    runs = [(r, rows, first_branch(rows)) for r, rows in runs]
    colors = {b: BRANCH_COLORS[i % len(BRANCH_COLORS)]
              for i, b in enumerate(dict.fromkeys(r.get("branch") for r in recs))}
    sub = vesicle_subtitle(cfg, recs)
    c0_axis = "membrane.spontaneous_curvature" in [cfg["sweep"][a]["key"] for a in ("x", "y")]
    figures = ((("phase_diagram.png", vesicle_diagram),) if c0_axis else ()) + (("branches.png", branches),)
    return _drawn(figures, (out, cfg, runs, lines, fold_rows, colors, sub), log)


def vesicle_subtitle(cfg: dict, recs: list) -> str:
    """k, R0, the scan and the mesh the cases share."""
    R0 = math.sqrt(cfg["vesicle"]["area"] / (4 * math.pi))
    scan = cfg["scan"]
    parts = [f"k = {number(cfg['membrane']['bending_rigidity'])} pN nm", f"R0 = {number(R0)} nm",
             "e = E / (8 pi kappa), c0 = 2 C R0"]
    if scan["parameter"]:
        parts.append(f"{scan['parameter']} {number(scan['start'])} to {number(scan['stop'])} ({scan['method']}"
                     + (", some branches their own" if any(k.startswith("scan.") for b in (cfg["sweep"].get("branches")
                                                                                         or {}).values()
                                                          for k in flatten(b or {})) else "") + ")")
    if cfg["mesh"]["intervals"]:
        parts.append(f"{cfg['mesh']['intervals']} intervals")
    return SEPARATOR.join(parts)


def _c0(rows: list, rec: Optional[dict] = None, cfg: Optional[dict] = None) -> float:
    """The c0 of a case: its rows', or (none converged) its axis value of C times 2 R0."""
    for r in rows:
        try:
            return float(r["reduced_spontaneous_curvature"])
        except (KeyError, TypeError, ValueError):
            continue
    C = ((rec or {}).get("axes") or {}).get("membrane.spontaneous_curvature")
    if C is None or cfg is None:
        return math.nan
    return 2 * C * math.sqrt(cfg["vesicle"]["area"] / (4 * math.pi))


def _traced_folds(rec: dict) -> list:
    """[(v, turn)] of a case's traced folds."""
    return [(f["value"], f.get("turn")) for f in rec.get("folds") or [] if f.get("kind") == "traced"]


def vesicle_diagram(out: Path, cfg: dict, runs: list, lines: list, fold_rows: list, colors: dict, sub: str) -> Path:
    from ..sweeps.vesicle_folds import line_points
    from ..verify import closed_forms as cf
    fig, ax = subplots(figsize=(8.0, 5.6), layout="constrained")
    c0s = [c for c in (_c0(rows, r, cfg) for r, rows, _ in runs) if math.isfinite(c)]
    c0s += [p[0] for row in fold_rows for p in line_points(row)]
    vmin = min([b["v"][0] for _, _, b in runs if b is not None] + [0.5])
    # each case's branch: the v it spans before its first jump, at its c0 (the branches side by side)
    nb = max(1, len(colors))
    span = (max(c0s) - min(c0s)) if c0s else 1.0
    gap = 0.012 * max(span, 1.0)
    for i, (b_label, col) in enumerate(colors.items()):
        sel = [(rows, b) for r, rows, b in runs if r.get("branch") == b_label and b is not None]
        for k, (rows, b) in enumerate(sel):
            y = _c0(rows) + (i - (nb - 1) / 2) * gap
            ax.plot([b["v"][0], b["v"][-1]], [y, y], "-", color=col, lw=2.5, alpha=0.35,
                    label=f"{b_label or 'cases'}: v covered" if k == 0 else None)
    v = np.linspace(cf.SYMMETRIC_LIMIT_V, 0.985, 200)
    ax.plot(v, cf.limit_line(v, "pear"), "k-", lw=1.3, label=r"$L^{pear}$ (limit shapes, closed form)")
    vs = np.linspace(0.3, 0.985, 200)
    ax.plot(vs, cf.limit_line(vs, "stomatocyte"), "k--", lw=1.3, label=r"$L^{sto}$ (closed form)")
    pairs = list(dict.fromkeys(r["pair"] for r in lines))
    for j, pair in enumerate(pairs):
        pts = sorted((r["c0"], r["v"], bool(r.get("lowest"))) for r in lines
                     if r["pair"] == pair and r["status"] == "crossing" and r["c0"] is not None)
        if not pts:
            continue
        m, col = PAIR_MARKERS[j % len(PAIR_MARKERS)], f"C{(j + 3) % 10}"
        # the line through the points; filled: a transition of the lowest branch, open: metastable
        ax.plot([p[1] for p in pts], [p[0] for p in pts], "-" if all(p[2] for p in pts) else ":", color=col, lw=1.2)
        for low, words in ((True, "lowest"), (False, "metastable")):
            sel = [p for p in pts if p[2] == low]
            if sel:
                ax.plot([p[1] for p in sel], [p[0] for p in sel], m, color=col, ms=6, mfc=col if low else "w",
                        label=f"equal energy {pair} ({words})")
        vmin = min(vmin, min(p[1] for p in pts))
    for row in fold_rows:
        pts = line_points(row)
        if len(pts) > 1:
            ax.plot([p[1] for p in pts], [p[0] for p in pts], "-", color="tab:orange", lw=2.0,
                    label=f"fold line{' of ' + row['branch'] if row.get('branch') else ''} ({row['status']})")
            vmin = min(vmin, min(p[1] for p in pts))
    folds = [(v_, _c0(rows)) for r, rows, _ in runs for v_, turn in _traced_folds(r) if math.isfinite(_c0(rows))]
    if folds:
        ax.plot([f[0] for f in folds], [f[1] for f in folds], "kx", ms=7, label="traced folds of the cases")
    lost = [(r["scan"]["start"], _c0(rows, r, cfg)) for r, rows, b in runs if b is None]
    lost = [q for q in lost if q[0] is not None and math.isfinite(q[1])]
    if lost:
        ax.plot([q[0] for q in lost], [q[1] for q in lost], "o", color="0.5", mfc="w", ms=7,
                label="a case with no converged row (at its scan.start)")
    lo, hi = (min(c0s), max(c0s)) if c0s else (-1.0, 1.0)
    pad = max(0.5, 0.1 * (hi - lo))
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlim(max(0.0, vmin - 0.03), 1.0)
    ax.set_xlabel("reduced volume v")
    ax.set_ylabel(r"reduced spontaneous curvature $c_0 = 2 C R_0$")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    head = title(fig, cfg.get("name", ""), "the (v, c0) plane: where two branches have equal energy, fold lines, "
                 "and the limit lines", sub)
    return save(fig, out / "phase_diagram.png", head, sub)


def branches(out: Path, cfg: dict, runs: list, lines: list, fold_rows: list, colors: dict, sub: str) -> Path:
    """e against v, one panel per axis value, one colour per branch (solid: the rows before a
    run's first jump; dots: after it, another branch); the crossings marked."""
    groups: dict = {}
    for r, rows, b in runs:
        groups.setdefault(tuple((r.get("axes") or {}).items()), []).append((r, rows, b))
    n = len(groups)
    ncol = min(3, n)
    nrow = math.ceil(n / ncol)
    fig, axes = subplots(nrow, ncol, figsize=(4.2 * ncol + 0.4, 3.4 * nrow + 0.6), squeeze=False,
                         layout="constrained")
    for ax, (key, members) in zip(axes.flat, groups.items()):
        for r, rows, b in members:
            col = colors.get(r.get("branch"), "k")
            ok = [x for x in rows if x.get("status") in OK_STATUS]
            if ok:
                ax.plot(column(ok, "reduced_volume"), column(ok, "energy_reduced"), ".", color=col, ms=2.5, alpha=0.5)
            if b is not None:
                ax.plot(b["v"], b["e"], "-", color=col, lw=1.5, label=r.get("branch") or "case")
        xs = [x for x in lines if tuple((x.get("axes") or {}).items()) == key and x["status"] == "crossing"]
        for x in xs:
            ax.plot(x["v"], x["e"], "ko", ms=4, mfc="k" if x.get("lowest") else "w")
        # (only the transitions of the lowest branch named: metastable crossings crowd them)
        for k, x in enumerate(sorted((x for x in xs if x.get("lowest")), key=lambda x: x["v"])):
            ax.annotate(x["pair"], (x["v"], x["e"]), textcoords="offset points",
                        xytext=(5, 6) if k % 2 == 0 else (5, -12), fontsize=6)
        c0 = next((_c0(rows) for _, rows, _ in members if math.isfinite(_c0(rows))), math.nan)
        ax.set_title(", ".join(f"{k} {number(v)}" for k, v in key) + (f" (c0 = {c0:.4g})" if math.isfinite(c0) else ""),
                     fontsize=8)
        ax.set_xlabel("reduced volume v", fontsize=8)
        ax.set_ylabel(r"$e = E / 8\pi\kappa$", fontsize=8)
        ax.tick_params(labelsize=7)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    head = title(fig, cfg.get("name", ""), "energy branches (solid: each run before its first jump; "
                 "dots: its other rows; black: equal energy, open where another branch is lower)", sub)
    return save(fig, out / "branches.png", head, sub)
