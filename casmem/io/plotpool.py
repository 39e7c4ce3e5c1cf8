"""Plots in parallel, off the critical path: worker processes import matplotlib while the scan
runs (on the core the single-threaded solver leaves free) and render the figures side by side
when it ends. Falls back to plotting in-process where processes cannot be forked."""
from __future__ import annotations

import multiprocessing
import os
import signal
from pathlib import Path


def _warm() -> None:
    """Worker start: leave Ctrl-C to the main process, and import matplotlib now."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from . import plots
    plots.pyplot()


def _render(args) -> list:
    run_dir, figure = args
    from .plots import plot_run
    return plot_run(run_dir, (figure,))


class PlotPool:
    """`with PlotPool() as pool: ...; paths = pool.plot(run_dir)`."""

    def __init__(self, workers: int = 2):
        self.pool = None
        if (os.cpu_count() or 1) > 1 and "fork" in multiprocessing.get_all_start_methods():
            try:
                self.pool = multiprocessing.get_context("fork").Pool(workers, initializer=_warm)
            except OSError:          # no processes here: plot in-process
                self.pool = None

    def plot(self, run_dir) -> list[Path]:
        from .plots import FIGURES, plot_run
        if self.pool is None:
            return plot_run(run_dir)
        parts = self.pool.map(_render, [(str(run_dir), f) for f in FIGURES], chunksize=1)
        return [Path(p) for part in parts for p in part]

    def close(self) -> None:
        if self.pool is not None:
            self.pool.terminate()
            self.pool.join()
            self.pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
