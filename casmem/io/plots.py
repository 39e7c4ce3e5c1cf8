"""Plots of a run directory: profile gallery, tip curvature and energies vs the scan value."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..model.config import collar_band, get as cfg_get


def pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def read_summary(run_dir) -> list[dict]:
    with open(Path(run_dir) / "summary.csv") as f:
        return list(csv.DictReader(f))


def column(rows, key):
    out = []
    for r in rows:
        try:
            out.append(float(r[key]))
        except (ValueError, TypeError, KeyError):
            out.append(np.nan)
    return np.array(out)


def _xaxis(meta, rows):
    par = meta["config"]["scan"]["parameter"]
    if par == "coat.area" or par is None:
        return column(rows, "coat_area_nm2"), "coat area (nm$^2$)"
    return column(rows, "scan_value"), par


def plot_run(run_dir) -> list[Path]:
    run_dir = Path(run_dir)
    plt = pyplot()
    meta = json.loads((run_dir / "run.json").read_text())
    rows = read_summary(run_dir)
    if not rows:
        return []
    name = meta["config"].get("name", "")
    written = []
    ok = np.array([r["status"] in ("ok", "acceptable") for r in rows])
    x, xlabel = _xaxis(meta, rows)
    folds = meta.get("folds", [])
    load = meta["config"].get("load", {}) or {}
    pinch = load.get("type") == "collar_pinch"

    # profile gallery
    prof_path = run_dir / "profiles.npz"
    if prof_path.exists():
        P = np.load(prof_path)
        n = len(P["step"])
        pick = np.unique(np.linspace(0, n - 1, min(n, 6)).round().astype(int))
        fig, ax = plt.subplots(figsize=(7, 4.5))
        cmap = plt.get_cmap("viridis")
        collar = collar_band(lambda k: cfg_get(meta["config"], k)) if pinch else None
        for j, i in enumerate(pick):
            r, z, c = P["r_nm"][i], P["z_nm"][i], P["C_per_nm"][i]
            coat = np.abs(c) > 0.5 * max(np.abs(c).max(), 1e-300)
            band = None
            if collar is not None:
                a = P["area_nm2"][i]
                band = (a >= collar[0]) & (a <= collar[1])
            col = cmap(j / max(len(pick) - 1, 1))
            for sgn in (1, -1):
                ax.plot(sgn * r, z, color=col, lw=1.0, label=f"step {P['step'][i]}" if sgn == 1 else None)
                ax.plot(np.where(coat, sgn * r, np.nan), np.where(coat, z, np.nan), color="tab:red", lw=2.2, alpha=0.7)
                if band is not None:
                    ax.plot(np.where(band, sgn * r, np.nan), np.where(band, z, np.nan), color="tab:orange", lw=3, alpha=0.8)
        ax.set_aspect("equal")
        ax.set_xlabel("r (nm)")
        ax.set_ylabel("z (nm)")
        ax.set_title(f"{name}: profiles (coat red" + (", collar orange)" if pinch else ")"), fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        p = run_dir / "profiles.png"
        fig.savefig(p, dpi=130)
        plt.close(fig)
        written.append(p)

    # tip curvature
    fig, ax = plt.subplots(figsize=(6, 4))
    H = column(rows, "tip_curvature_per_nm")
    unstable = np.array([r.get("branch") == "unstable" for r in rows])
    if unstable.any():        # a traced curve: one line, stable and unstable points apart
        ax.plot(x[ok], H[ok], "-", color="0.6", lw=0.8)
        ax.plot(x[ok & ~unstable], H[ok & ~unstable], ".", color="tab:blue", label="stable")
        ax.plot(x[ok & unstable], H[ok & unstable], ".", color="tab:red", label="unstable")
    else:
        ax.plot(x[ok], H[ok], ".-", label="converged")
    jump = np.array(["jump" in r.get("flag", "") for r in rows])
    if jump.any():
        ax.plot(x[jump], H[jump], "rx", ms=9, label="after a jump")
    for f in folds:
        if f.get("kind") == "traced":
            ax.plot([f["value"]], [f["tip_curvature_per_nm"]], "ko", mfc="none", ms=9)
            ax.annotate(f"fold {f['value']:.6g}", (f["value"], f["tip_curvature_per_nm"]),
                        textcoords="offset points", xytext=(6, -12), fontsize=8)
        elif f["parameter"] in ("coat.area", meta["config"]["scan"]["parameter"]):
            ax.plot([f["value_last_on_branch"]], [f["tip_curvature_before_per_nm"]], "ko", mfc="none", ms=9)
            ax.annotate("fold", (f["value_last_on_branch"], f["tip_curvature_before_per_nm"]),
                        textcoords="offset points", xytext=(6, -12))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("tip mean curvature H(0) (1/nm)")
    ax.set_title(name)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = run_dir / "tip_curvature.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    written.append(p)

    # loads: force and energy against the tip depth (and tip curvature for a pinch)
    if load.get("type"):
        F = column(rows, "force_pN")
        against = [("tip_height_nm", "tip height Z (nm)")]
        if pinch or load.get("control") == "tip_curvature":
            against.append(("tip_curvature_per_nm", "tip curvature H(0) (1/nm)"))
        if meta["config"]["scan"]["parameter"] == "coat.area":
            against.append(("coat_area_nm2", "coat area (nm$^2$)"))
        fig, axes = plt.subplots(2, len(against), figsize=(5 * len(against), 6.5), squeeze=False)
        for j, (key, lab) in enumerate(against):
            xv = column(rows, key)
            axes[0, j].plot(xv[ok], F[ok], ".-")
            axes[0, j].set_ylabel(f"{load['type']} force (pN)")
            axes[1, j].plot(xv[ok], column(rows, "energy_total_kBT")[ok], ".-", label="total")
            axes[1, j].plot(xv[ok], column(rows, "energy_bending_H2_kBT")[ok], ".-", label="bending_H2 (paper)")
            axes[1, j].set_ylabel("membrane energy (k$_B$T)")
            axes[1, j].set_xlabel(lab)
            axes[1, j].legend(fontsize=7)
        fig.suptitle(f"{name}: force > 0 pulls deeper / squeezes", fontsize=9)
        fig.tight_layout()
        p = run_dir / "force.png"
        fig.savefig(p, dpi=130)
        plt.close(fig)
        written.append(p)

    # energies
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, lab in (("energy_total_kBT", "total = helfrich + tension + pressure"),
                     ("energy_helfrich_kBT", "helfrich: $\\int k(H-C)^2 dA$"),
                     ("energy_bending_H2_kBT", "bending_H2: $\\int k H^2 dA$ (paper)"),
                     ("energy_tension_kBT", "tension: $\\lambda_0 (A - \\pi R^2)$")):
        ax.plot(x[ok], column(rows, key)[ok], ".-", label=lab, ms=3)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("energy (k$_B$T)")
    ax.set_title(f"{name} (W = k(H-C)$^2$, k = 2$\\kappa$)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    p = run_dir / "energies.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    written.append(p)

    barriers = meta.get("barriers") or []
    if barriers:
        written.append(_plot_barrier(plt, run_dir, name, xlabel, barriers))
    return written


def _plot_barrier(plt, run_dir, name, xlabel, barriers):
    """Branch energies across the bistable range and the barrier from the open bud."""
    v = np.array([b["value"] for b in barriers])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for key, ax, title in (("total", axes[0], "total energy (the minimized functional)"),
                           ("bending_H2", axes[1], r"$\int k H^2 dA$ (the paper's comparison)")):
        for br, col in (("open", "tab:blue"), ("unstable", "tab:red"), ("closed", "tab:green")):
            ax.plot(v, [b[f"{br}_{key}_kBT"] for b in barriers], "o-", color=col, ms=3, label=br)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("energy (k$_B$T)")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    tw = axes[0].twinx()
    tw.plot(v, [b["barrier_total_kBT"] for b in barriers], "k--", lw=1)
    tw.set_ylabel("barrier E(unstable) - E(open) (k$_B$T, dashed)")
    fig.suptitle(f"{name}: branches in the bistable range", fontsize=9)
    fig.tight_layout()
    p = run_dir / "barrier.png"
    fig.savefig(p, dpi=130)
    plt.close(fig)
    return p
