"""What every scan method shares: steps, progress, interrupts, folds and events.

A driver walks a scan (`scan.method`) and records each solution as a `Step`. With a sink
(`StepSink`: the run directory's writer, casmem.io.rundir.RunWriter) each Step is handed over
with the driver's loop state after it, and the sink writes the full record (row, profile, meta,
the whole Solution, the state) that `--resume` continues from, bit for bit; the driver itself
builds no rows and writes no files. `Driver` says what a driver provides to the run pipeline.
Methods: the registry casmem.model.methods.SCAN_METHODS.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
from dataclasses import dataclass, field, replace
from typing import Callable, NamedTuple, Optional, Protocol

import numpy as np

from ..model.scene import Scene
from ..transcription.solution import Solution
from .outcomes import Fold, Stop, StepFlag, StopReason, flag_text, flags_of


class Reached(NamedTuple):
    """The last converged point on the way to a step."""
    value: Optional[float]
    solution: Optional[Solution]


@dataclass
class Step:
    """One recorded solution of a scan. Its row's `flag`: the flags' values, after "held:
    <what>; " on a traced point."""
    value: Optional[float]
    scene: Scene
    solution: Solution
    substeps: int = 1
    halvings: int = 0
    flags: tuple = ()                 # StepFlag values raised at this step, in order
    held: Optional[str] = None        # a traced point: the displacement held there
    reached: Optional[Reached] = None  # last converged on the way: of a failed step, or of one
                                       # ended early on a sub-step past the neck stop
    branch: Optional[str] = None      # None: "stable" when converged (a minimizer)
    meta: dict = field(default_factory=dict)    # what else this method records
    estimate: object = field(default=None, repr=False)   # the error control's Estimate of `solution`
    control_note: str = ""            # why the tolerance is not met (the error control's word)

    @property
    def flag(self) -> str:
        text = flag_text(self.flags)
        if self.held is None:
            return text
        return f"held: {self.held}" + (f"; {text}" if text else "")

    def flagged(self, *flags: StepFlag) -> "Step":
        """This step with `flags` raised too."""
        self.flags = self.flags + tuple(f for f in flags if f not in self.flags)
        return self


# the keys of a step record's meta besides the Step's own `meta` (casmem.io.steps writes them first)
BASE_META = ("step", "scan_value", "status", "ipopt_status", "message", "iterations", "seconds",
             "kkt_residual", "substeps", "halvings", "flag")


class StepSink(Protocol):
    """Where a driver hands its steps: casmem.io.rundir.RunWriter (the run directory)."""

    records: list       # the step records of a run being resumed (dicts: row, meta, state, folds, solution)

    def add_step(self, k: int, step: Step, state: dict, folds: list, events: list) -> None:
        """Step k, with the loop state after it, the folds found on the way to it and the
        event lines that came with it."""

    def amend_step(self, k: int, step: Step, state: dict) -> None:
        """Step k (the last) again, re-solved."""

    def event(self, text: str) -> None:
        """A line of the run's event log, now."""

    def annotate(self, **meta) -> None:
        """Facts about the whole run (e.g. the barriers of a traced bistable range)."""


class Interrupts:
    """SIGINT/SIGTERM become a flag that the scan checks between solves.

    CasADi catches a KeyboardInterrupt raised inside IPOPT's callbacks, warns and
    lets IPOPT go on (the interrupted evaluation counts as failed, so the step may
    even take a different path): Ctrl-C would often be lost. With a flag nothing is
    raised inside IPOPT; the scan raises KeyboardInterrupt itself before the next
    solve, between whole steps' records. A second signal exits at once (every file
    is written by atomic rename, so that is safe too).
    """

    SIGNALS = ("SIGINT", "SIGTERM")

    def __init__(self):
        self.caught = None
        self._old = {}

    def __enter__(self):
        self.caught = None
        if threading.current_thread() is threading.main_thread():
            for name in self.SIGNALS:
                sig = getattr(signal, name)
                try:
                    self._old[sig] = signal.signal(sig, self._handler)
                except (ValueError, OSError):   # not settable here: keep the default
                    pass
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}
        return False

    def _handler(self, signum, frame):
        if self.caught is not None:       # the second one: stop now
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        self.caught = signum
        os.write(2, b"\ncasmem: stopping after the current solve (interrupt again to stop at once)\n")

    def check(self):
        if self.caught is not None:
            raise KeyboardInterrupt(signal.Signals(self.caught).name)


class Progress:
    """A progress bar (tqdm, shown after 2 s on a terminal); a no-op when disabled or absent."""

    def __init__(self, enabled: bool, label: str, total=None, initial: int = 0, unit: str = "step",
                 file=None):
        self.bar = None
        if not enabled:
            return
        if file is None and not (sys.stderr is not None and sys.stderr.isatty()):
            return               # tqdm would hide itself off a terminal (disable=None): skip its import
        try:
            from tqdm import tqdm
        except ImportError:      # progress is a nicety, never a failure
            return
        # the whole label; on a terminal only (disable=None), unless a file is given
        self.bar = tqdm(total=total, initial=initial, delay=0.0 if file else 2.0, unit=unit,
                        disable=False if file else None, file=file, dynamic_ncols=file is None, desc=label)

    def update(self, note: str = "") -> None:
        if self.bar is not None:
            self.bar.update(1)
            if note:
                self.bar.set_postfix_str(note)

    def close(self, complete: bool = False) -> None:
        """complete: the scan ended early by a rule (a stop, not a failure): fill the bar."""
        if self.bar is not None:
            if complete and self.bar.total:
                self.bar.n = self.bar.total
                self.bar.refresh()
            self.bar.close()


class Driver:
    """Base of the scan methods. Subclasses implement `walk()` (the scan loop, which calls
    `emit` for each step) and `restore(records)` (their loop state from step records).

    What a driver provides to the run pipeline once `run()` returns: `steps` (the Steps, in
    order), `folds` (Fold records), `barriers` (energy barriers of a traced bistable range, a
    list of dicts; [] when there is none), `stop` (the Stop that ended it, or None),
    `located` (the registered events located on the walk, (name, Root)) and
    `planned_steps()` (the values planned, None when not fixed in advance)."""

    method = ""

    def __init__(self, scene: Scene, sink: Optional[StepSink] = None, progress: bool = True,
                 on_step: Optional[Callable[[Step], None]] = None, interrupts: Optional[Interrupts] = None):
        from .control import ErrorControl
        self.error_control = ErrorControl(scene)         # from the mesh keys as given
        self.scene = scene = self.error_control.working(scene)
        self.sink = sink
        self.progress = progress
        self.on_step = on_step
        self.steps: list[Step] = []
        self.folds: list[Fold] = []
        self.barriers: list = []
        self.stop: Optional[Stop] = None
        self.par = scene.get("scan.parameter")
        dim = scene.dimensionless()
        self.R0, self.c0 = dim.R0, dim.c0
        # a walk run inside another's step (a traced step) shares its caller's interrupts
        self.interrupts = interrupts or Interrupts()
        self._pending_folds: list[Fold] = []
        self.bar = Progress(False, "")
        self.events: dict = {}          # name -> Event watched on this walk (casmem.solvers.core.events)
        self._pending_events: list[str] = []
        self.located: list = []         # (name, Root) of the registered events located so far
        self.record_estimates = True    # False in a sub-walk (nothing of it is recorded)
        self.estimate_seconds = 0.0     # the error estimates' share of the walk

    @property
    def stopped_by(self) -> str:
        """Why the scan stopped, for people ("" if it did not)."""
        return self.stop.message if self.stop is not None else ""

    @property
    def found_folds(self) -> bool:
        """Folds recorded or found on the way to the next step."""
        return bool(self.folds or self._pending_folds)

    # --- the scan --------------------------------------------------------------------
    def run(self):
        """Walk the scan; with a resumed writer, continue from its last finished step."""
        records = getattr(self.sink, "records", None) or []
        if self.sink is not None and self.error_control.estimating:
            from .accuracy import FLOORS_TEXT, METHOD
            self.sink.annotate(error_estimate={"method": METHOD, "tolerance": self.error_control.tol,
                                               "meaning": FLOORS_TEXT, "adaptive": self.error_control.adaptive})
        state = self.restore(records) if records else None
        with self.interrupts:
            try:
                self.walk(state)
            finally:
                self.bar.close(complete=self.stop is not None and self.stop.reason is not StopReason.FAILURES)
        return self

    def walk(self, state) -> None:
        raise NotImplementedError

    def planned_steps(self):
        """How many steps the scan plans (None: not fixed in advance, e.g. a trace's points)."""
        return None

    def restore(self, records: list):
        raise NotImplementedError

    def scene_at(self, value) -> Scene:
        return self.scene if self.par is None or value is None else self.scene.with_value(self.par, value)

    def check_interrupt(self) -> None:
        self.interrupts.check()

    # --- events (casmem.solvers.core.events) ----------------------------------------------------
    def point_at(self, x: float, a, b):
        """The walk's point at coordinate x (`coordinate`) between its points a and b (None if
        it does not solve): what a registered event is located on."""
        raise NotImplementedError

    def coordinate(self, point) -> float:
        """The coordinate events are located in between two points (default: the parameter)."""
        return point.value

    def check_events(self, a, b) -> Optional[Stop]:
        """The generic rule for registered events the driver does not act on itself: an event
        detected between points a and b is located between them (the bracketing root finder,
        each probe `point_at`), kept in `located` as (name, Root) and logged in run.json's events,
        and, if terminal, stops the walk after b. Returns that Stop, or None."""
        from .core.roots import Probe, failed
        stop = None
        for ev in self.events.values():
            if ev.builtin or not ev.detect(a, b):
                continue

            def evaluate(x, search, ev=ev):
                p = self.point_at(x, search.a.data, search.b.data)
                return failed(x) if p is None else Probe(x, ev.value(p), p)
            root = ev.locate(evaluate, a, b, x=self.coordinate)
            self.located.append((ev.name, root))
            text = ev.message(root)
            self.note_event(text)
            if ev.terminal and stop is None:
                stop = Stop(ev.stop or StopReason.EVENT, text)
        return stop

    def note_event(self, text: str) -> None:
        """A line of run.json's events, written with the next step (an interrupted step leaves none)."""
        self._pending_events.append(text)

    def event(self, text: str) -> None:
        """A line of run.json's events, written now."""
        if self.sink is not None:
            self.sink.event(text)

    def annotate(self, **meta) -> None:
        """Facts about the whole run for run.json (the sink's)."""
        if self.sink is not None:
            self.sink.annotate(**meta)

    def start_progress(self, total=None, initial: int = 0, unit: str = "step") -> None:
        self.bar = Progress(self.progress, self.scene.get("name"), total, initial, unit)

    # --- recording ---------------------------------------------------------------------
    def add_fold(self, fold: Fold) -> None:
        """Kept aside until the next step is recorded: an interrupted step leaves no trace."""
        self._pending_folds.append(fold)

    def estimate_of(self, sol: Solution):
        """The error estimate of a solution (casmem.solvers.accuracy.estimate), timed."""
        from .accuracy import estimate
        est = estimate(sol, self.scene)
        self.estimate_seconds += est.seconds
        return est

    def estimates_done(self, k: int) -> list:
        """(step, worst estimate) of the steps before k whose estimate was computed there."""
        return [(j, s.meta["error_estimate"]) for j, s in enumerate(self.steps[:k])
                if s.meta.get("error_from_step") == j]

    def estimate_due(self, step: Step, k: int) -> bool:
        """Whether step k computes its error estimate (else it carries the last one, grown:
        `carried`): `estimate_due` of the estimates so far, on a new mesh (Solution.remeshed:
        the error changes with the nodes), and under the error control whenever the carried
        estimate would exceed DUE x the tolerance (the control acts on computed ones only)."""
        done = self.estimates_done(k)
        if step.solution.remeshed or estimate_due(k, done, self.scene.get("solver.error_every"), step.flags):
            return True
        ctl = self.error_control
        if not ctl.adaptive:
            return False
        from .accuracy import worst
        return not worst(carried(self.steps, k)[0]) <= DUE * ctl.tol

    def control_estimate(self, step: Step, k: int):
        """The estimate the error control acts on at step k (the continuation's step, the
        tracer's point), or None when it does not act there: no adaptive control, not recorded
        (a local trace's points), not converged, or no estimate due."""
        ctl = self.error_control
        if not (ctl.adaptive and self.record_estimates) or not step.solution.converged:
            return None
        if not self.estimate_due(step, k):
            return None
        return self.estimate_of(step.solution)

    def estimate_error(self, step: Step, k: int) -> None:
        """step.meta's error estimates (casmem.solvers.accuracy; the error control's, when it
        made one), computed when due (`estimate_due`), else carried from the last one grown at
        the rate of the last two (`carried`); a function of the recorded steps and this step's
        solution only, so a resumed run writes the same. A row that misses solver.accuracy is
        flagged inaccurate, with the reason in its message."""
        if not self.error_control.estimating or not self.record_estimates or not step.solution.converged:
            return
        est = step.estimate
        if est is None and self.estimate_due(step, k):
            est = step.estimate = self.estimate_of(step.solution)
        if est is not None:
            if est.solution is not None:        # (the control's warm start, done with: not kept per row)
                est = step.estimate = replace(est, solution=None)
            errors, j = dict(est.errors), k
        else:
            errors, j = carried(self.steps, k)
        from .accuracy import worst
        step.meta["error_estimates"] = errors
        step.meta["error_estimate"] = worst(errors)
        step.meta["error_from_step"] = j
        tol = self.error_control.tol
        if tol is not None and not step.meta["error_estimate"] <= tol:
            note = step.control_note
            if not note:
                from .control import Outcome
                note = self.error_control.why_not(Outcome(step.solution, est if est is not None else _Carried(errors)))
            if est is None:
                note = note.replace("error estimate", f"error estimate (carried from step {j})", 1)
            msg = step.solution.message
            step.solution = replace(step.solution, message=f"{msg}; {note}" if msg else note)
            step.flagged(StepFlag.INACCURATE)

    def emit(self, step: Step, state: dict) -> None:
        """Record one step (and the folds found on the way to it) with the loop state after it."""
        self.estimate_error(step, len(self.steps))
        folds, self._pending_folds = self._pending_folds, []
        notes, self._pending_events = self._pending_events, []
        self.folds.extend(folds)
        self.steps.append(step)
        if self.sink is not None:
            self.sink.add_step(len(self.steps) - 1, step, state, folds, notes)
        if self.on_step is not None:
            self.on_step(step)

    def amend_last(self, step: Step, state: dict) -> None:
        """Replace the last recorded step (the tracer's switch of control re-solves it)."""
        self.estimate_error(step, len(self.steps) - 1)
        self.steps[-1] = step
        if self.sink is not None:
            self.sink.amend_step(len(self.steps) - 1, step, state)

    def restored_steps(self, records: list) -> list[Step]:
        """The Steps of the records (each the recorded Solution, bit for bit)."""
        out = []
        for rec in records:
            m = rec["meta"]
            v = m["scan_value"]
            extra = {k: m[k] for k in m if k not in BASE_META}
            held = m.get("held")           # a traced point's (its flag is "held: <it>[; flags]")
            flag = m.get("flag", "")
            if held is not None:
                flag = flag.partition("; ")[2]
            out.append(Step(v, self.scene_at(v), rec["solution"], m.get("substeps", 1), m.get("halvings", 0),
                            flags_of(flag), held,
                            branch=rec["row"].get("branch") or None, meta=extra))
        self.folds = [Fold.from_dict(f) for f in records[-1]["folds"]] if records else []
        return out


DUE = 0.25      # under the error control, an estimate is computed where the carried one exceeds DUE x tolerance


@dataclass
class _Carried:
    """A carried estimate, as control.why_not reads one."""
    errors: dict

    @property
    def worst(self) -> float:
        from .accuracy import worst
        return worst(self.errors)


def carried(steps: list, k: int):
    """(errors, step) for a step k whose estimate is not computed: the last computed one's
    errors grown at the rate of the last two computed ones (per step, never below 1) over the
    steps since: a conservative carry (the error of a scan grows smoothly between estimates,
    which are computed every step where it does not: `estimate_due`)."""
    done = [(j, s_) for j, s_ in enumerate(steps[:k]) if s_.meta.get("error_from_step") == j]
    j2, s2 = done[-1]
    rate = 1.0
    if len(done) >= 2:
        j1, s1 = done[-2]
        e1, e2 = s1.meta["error_estimate"], s2.meta["error_estimate"]
        if np.isfinite(e1) and np.isfinite(e2) and e1 > 0 and e2 > e1:
            rate = (e2 / e1) ** (1.0 / (j2 - j1))
    g = rate ** (k - j2)
    return {name: e * g for name, e in s2.meta["error_estimates"].items()}, j2


def estimate_due(k: int, done: list, every: int, flags: tuple = ()) -> bool:
    """Whether step k computes its error estimate: the first two, jump and stop rows, and then
    at a gap that doubles (1, 2, 4, ... up to `every`) while the last two estimates agree within a
    factor 2, and falls back to 1 when they do not (a closing neck: the error grows fast).
    `done`: the (step, estimate) pairs computed so far; `flags`: the step's StepFlags."""
    if len(done) < 2 or StepFlag.JUMP in flags or StepFlag.STOP in flags:
        return True     # (the first two: a first solve's estimate includes IPOPT's tolerance)
    (k2, e2), (k1, e1) = done[-1], done[-2]
    gap = k2 - k1
    steady = np.isfinite(e1) and np.isfinite(e2) and min(e1, e2) > 0 and max(e1, e2) <= 2 * min(e1, e2)
    return k - k2 >= (min(2 * gap, every) if steady else 1)

