"""Worker processes that a sweep survives: a dead worker fails only its own job.

joblib's process pools cannot say which task a dead worker held: loky aborts the whole map
(TerminatedWorkerError, every other running task lost with it) and multiprocessing.Pool waits
forever for the lost task. Here each worker runs one job at a time, sent over its own socket,
so when a worker's socket closes without an answer the parent knows the job it held. That job
runs once more in a new worker (a sweep case continues from its step records); if that worker
dies too, the job is given up with the reason (`lost`): SIGKILL is what the kernel's
out-of-memory killer sends, SIGSEGV a crash. The other jobs go on.

Workers die with their parent. Each inherits the read end of a pipe (its lifeline) whose
write end only the parent holds, and a thread in the worker blocks reading it: when the parent
dies, even by SIGKILL, the kernel closes the write end, the read returns, and the worker exits
at once. That needs no polling, works on any POSIX system, and a parent already dead when the
worker starts is seen as soon as the thread runs (the pipe is then already closed). Linux's
PR_SET_PDEATHSIG is not used: it exists on Linux only and fires when the parent *thread* that
started the worker ends, not the process.

A worker is a fresh interpreter (`python -c`, this interpreter, the parent's sys.path) that
imports only casmem: the parent's main script is not run again, so a script that calls
casmem.sweep needs no `if __name__ == "__main__":` guard (multiprocessing's spawn would run it
again in every worker), and nothing of a parent that holds threads is forked.
"""
from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
from collections import deque
from typing import Callable, Iterable, Iterator, Optional

# a worker that could not start this many times in a row, with none running: give up
START_FAILURES = 3
# seconds a stopped worker gets to exit before it is killed
STOP_GRACE = 10.0


class WorkersUnavailable(RuntimeError):
    """No worker process could be started."""


def describe_exit(code: Optional[int]) -> str:
    """What happened to a worker process, from its exit code (-N: signal N), as a verb phrase."""
    if code is None:
        return "ended for an unknown reason"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        if name == "SIGKILL":
            return "was killed by SIGKILL (the kernel's out-of-memory killer, or kill -9)"
        if name in ("SIGSEGV", "SIGBUS", "SIGABRT", "SIGILL", "SIGFPE"):
            return f"crashed ({name})"
        return f"was stopped by {name}"
    return f"exited with code {code}"


# ------------------------------------------------------------------------- the worker
_BOOT = ("import sys\n"
         "try:\n"
         "    from casmem.pipeline.pool import _main\n"
         "    _main(int(sys.argv[1]), int(sys.argv[2]))\n"
         "except KeyboardInterrupt:\n"
         "    pass\n")
MARK = "casmem.pipeline.pool"       # in every worker's command line


def _main(fd: int, lifeline: int) -> None:
    """A worker process: watch the lifeline, take the parent's sys.path, run jobs."""
    from multiprocessing.connection import Connection

    def watch():
        while os.read(lifeline, 64):
            pass
        os._exit(1)            # the parent is gone
    threading.Thread(target=watch, name="casmem-lifeline", daemon=True).start()
    conn = Connection(fd)
    try:
        kind, path = conn.recv()
    except (EOFError, OSError, KeyboardInterrupt):
        return
    sys.path[:] = list(path) + [p for p in sys.path if p not in path]
    _worker(conn)


def _portable(exc: BaseException) -> BaseException:
    try:
        pickle.dumps(exc)
        return exc
    except Exception:       # noqa: BLE001 - an exception that cannot cross the socket
        return RuntimeError(f"{type(exc).__name__}: {exc}")


def _worker(conn) -> None:
    """A worker's loop: ("ready", pid), then for each (fn, job) received ("ok", fn(job)) or
    ("raised", exception); None ends it. Interrupted (SIGINT, or SIGTERM during a scan, which
    stops after the current solve), it says so and ends: no traceback on the terminal."""
    try:
        conn.send(("ready", os.getpid()))
        while True:
            msg = conn.recv()
            if msg is None:
                return
            fn, job = msg
            try:
                reply = ("ok", fn(job))
            except KeyboardInterrupt:
                conn.send(("interrupted", None))
                return
            except BaseException as exc:     # noqa: BLE001 - handed to the parent
                reply = ("raised", _portable(exc))
            try:
                conn.send(reply)
            except Exception as exc:         # noqa: BLE001 - a result that cannot cross the socket
                conn.send(("raised", RuntimeError(f"the result could not be sent: {type(exc).__name__}: {exc}")))
    except (KeyboardInterrupt, EOFError, OSError):
        return


# ------------------------------------------------------------------------- the parent
def _env() -> dict:
    """The worker's environment: the parent's, with its sys.path first on PYTHONPATH so the
    worker imports the same casmem."""
    path = [p or os.getcwd() for p in sys.path if isinstance(p, str)]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(path))


class _Worker:
    def __init__(self):
        import socket
        import subprocess
        from multiprocessing.connection import Connection
        ours, theirs = socket.socketpair()
        life_r, life_w = os.pipe()
        try:
            self.popen = subprocess.Popen([sys.executable, "-c", _BOOT, str(theirs.fileno()), str(life_r), MARK],
                                          pass_fds=(theirs.fileno(), life_r), stdin=subprocess.DEVNULL,
                                          env=_env())
        except BaseException:
            ours.close()
            os.close(life_w)
            raise
        finally:
            theirs.close()
            os.close(life_r)
        self.conn = Connection(ours.detach())
        self.lifeline = life_w       # closed by the kernel when this process dies: the worker exits
        self.ready = False
        self.task = None             # (job, deaths) while it runs one
        try:
            self.conn.send(("init", list(sys.path)))
        except OSError:              # it died at once: its socket says so next
            pass

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def close(self) -> None:
        self.conn.close()
        try:
            os.close(self.lifeline)
        except OSError:
            pass


class WorkerPool:
    """Up to `workers` worker processes (module docstring); use as a context manager so that
    the workers are stopped however the sweep ends."""

    def __init__(self, workers: int, log: Optional[Callable[[str], None]] = None):
        self.max = max(1, int(workers))
        self.log = log or (lambda s: None)
        self.live: list[_Worker] = []
        self.start_failures = 0
        self.last_start_error = ""
        self.label = str

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False

    # --- starting and stopping ---------------------------------------------------------
    def _start(self) -> bool:
        try:
            self.live.append(_Worker())
            return True
        except OSError as exc:       # e.g. EAGAIN: the process limit
            self._start_failed(f"{type(exc).__name__}: {exc}")
            return False

    def _start_failed(self, why: str) -> None:
        self.start_failures += 1
        self.last_start_error = why
        if self.start_failures >= START_FAILURES and not any(w.ready for w in self.live):
            raise WorkersUnavailable(f"no worker process could be started ({why})")

    def stop(self) -> None:
        """Idle workers are told to end, busy ones get SIGTERM; any still alive after
        STOP_GRACE seconds is killed."""
        import subprocess
        import time
        for w in self.live:
            try:
                if w.task is None and w.ready:
                    w.conn.send(None)
                elif w.alive():
                    w.popen.terminate()
            except OSError:
                pass
        deadline = time.monotonic() + STOP_GRACE
        for w in self.live:
            try:
                w.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                w.popen.kill()
                w.popen.wait()
            w.close()
        self.live = []

    # --- running -----------------------------------------------------------------------
    def imap_unordered(self, fn: Callable, jobs: Iterable, lost: Callable,
                       retried: Optional[Callable] = None, label: Callable = str) -> Iterator:
        """Yield fn(job) for every job as they finish (any order). A job whose worker died
        runs once more in a new worker, as retried(job, reason) (default: the same job); if
        that worker dies too, lost(that job, reason) is yielded in its place (reason: what
        happened to the second worker, describe_exit). An exception fn raised is raised here.
        WorkersUnavailable if no worker can be started. label(job) names a job in the log."""
        from multiprocessing.connection import wait
        pending = deque((job, 0) for job in jobs)
        retried = retried or (lambda job, reason: job)
        self.label = label
        while pending or any(w.task is not None for w in self.live):
            idle = sum(w.task is None for w in self.live)
            while len(self.live) < self.max and len(pending) > idle and self.start_failures < START_FAILURES:
                if not self._start():
                    break
                idle += 1
            if not self.live:
                raise WorkersUnavailable(f"no worker process could be started ({self.last_start_error})")
            # an idle ready worker takes a pending job now: a job put back by a dead worker's retry
            # would otherwise wait for a message from a worker that has none to send (a hang,
            # seen once in CI: the retried job pending, the other worker idle in recv)
            for w in self.live:
                if w.ready and w.task is None and pending:
                    self._give(w, fn, pending)
            by_conn = {w.conn: w for w in self.live}
            for w in [by_conn[c] for c in wait(list(by_conn))]:
                try:
                    if not w.conn.poll():
                        continue
                    msg = w.conn.recv()
                except (EOFError, OSError):     # its end closed: the worker died
                    msg = None
                if msg is None or msg[0] == "interrupted":
                    reason = ("was interrupted (SIGINT or SIGTERM)" if msg is not None else None)
                    yield from self._died(w, pending, lost, retried, reason)
                    continue
                kind, value = msg
                if kind == "ready":
                    w.ready = True
                    self.start_failures = 0
                elif kind == "ok":
                    w.task = None
                    yield value
                elif kind == "raised":
                    w.task = None
                    raise value
                if w.task is None and pending:
                    self._give(w, fn, pending)

    @staticmethod
    def _give(w: _Worker, fn: Callable, pending: deque) -> None:
        """The next pending job to worker w."""
        w.task = pending.popleft()
        try:
            w.conn.send((fn, w.task[0]))
        except OSError:      # it died just now: its socket says so next
            pass

    def _died(self, w: _Worker, pending: deque, lost, retried, reason=None):
        import subprocess
        try:
            w.popen.wait(5.0)
        except subprocess.TimeoutExpired:     # its socket closed, yet it runs: end it
            w.popen.kill()
            w.popen.wait()
        reason = reason or describe_exit(w.popen.returncode)
        w.close()
        self.live.remove(w)
        if w.task is None:
            if not w.ready:             # it never got going: the start failed, not a job
                self._start_failed(f"a new worker process {reason}")
            return
        job, deaths = w.task
        if deaths == 0:
            self.log(f"the worker process running {self.label(job)} {reason}; retrying it once in a new worker")
            pending.appendleft((retried(job, reason), 1))
            return
        self.log(f"the worker process retrying {self.label(job)} {reason}; given up")
        yield lost(job, reason)
