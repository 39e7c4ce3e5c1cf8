"""An output folder: which of its files are casmem's (the manifest) and who writes it now (the lock).

casmem deletes or overwrites a file only if the folder's manifest, `.casmem.json`, lists it, or
it is a step record (checkpoints/step_NNNNN.npz) of a run the manifest names (or a zip cut short
in casmem's own checkpoints/), or the temp file of such a file (`.<name>.<random>.tmp`, what a
killed atomic write leaves). Every other file is
the user's and is never touched. A file is listed *before* it is first written, so a kill can
leave a listed file missing, never an unlisted file of casmem's.

A run, a sweep or a sweep case needs a folder of its own: new, empty, or casmem's of the same
kind (its manifest says so). Any other non-empty folder is refused with a message naming it and
the way out (another --out, or `force`, after which casmem writes beside the user's files and
still removes only its own). A file casmem is about to write that exists and is not casmem's
is refused even with `force`. Reports (`casmem check`) only need their own two files.

One writer at a time: the claim takes an exclusive `fcntl.flock` on `.casmem.lock` for as long
as the writer lives; a second claim (another process, or a second writer in this one) is refused
at once, naming the process that holds it. The kernel releases the lock when its process dies
however it dies (kill -9 included), so a stale lock never blocks a folder; it also works on NFS
(emulated there by byte-range locks). The lock file stays (removing it would let two processes
lock two different files of one name); it holds the holder's pid, host and command. (flock from
the standard library rather than the filelock package: on POSIX filelock is this same call, and
the holder's line needs a file of our own anyway. A file system or platform without locks is
written unguarded, with a note.)

Folders written by casmem before manifests existed (run.json with `casmem_run`, sweep.json with
`casmem_sweep`, case.json with `casmem_sweep_case`) say so too: they are adopted with the files
casmem writes under those names.
"""
from __future__ import annotations

import errno
import glob
import hashlib
import json
import os
import re
import socket
import sys
import time
from pathlib import Path
from typing import Optional

from .atomic import OutputError, TMP_SUFFIX, WriteFailed, atomic_write, prepare_dir, reason

try:
    import fcntl
except ImportError:          # not a POSIX system: folders are written without a lock (and say so)
    fcntl = None

MANIFEST = ".casmem.json"
LOCK = ".casmem.lock"
FORMAT = 1

# What casmem writes in a folder of each kind (tests check the figures against these names).
RUN_FILES = ("run.json", "summary.csv", "profiles.npz", "checkpoints")
RUN_PLOTS = ("profiles.png", "shapes.png", "tip_curvature.png", "force.png", "energies.png", "barrier.png")
CASE_FILE = "case.json"
SWEEP_FILES = ("sweep.csv", "sweep.json", "cusps.csv", "cusps.json", "cases")
SWEEP_PLOTS = ("phase_diagram.png", "cusp.png")
# a vesicle sweep's (v, c0) lines and figures besides (casmem.pipeline.sweep, sweep_names)
VESICLE_SWEEP_FILES = ("lines.csv", "lines.json", "fold_lines.csv", "fold_lines.json")
VESICLE_SWEEP_PLOTS = ("phase_diagram.png", "branches.png")
REPORTS = ("check.csv", "check.json")
KINDS = ("run", "case", "sweep", "files")    # files: a folder casmem only put reports into

CHECKPOINTS = "checkpoints"
STEP = re.compile(r"step_\d+\.npz")
_TEMP = re.compile(r"\.(.+)\.[0-9A-Za-z]+" + re.escape(TMP_SUFFIX))
_PROBE = "casmem-write-test"                  # prepare_dir's probe file


class Busy(OutputError):
    """Another writer holds the folder (the CLI exits with 2)."""


class NotCasmems(OutputError):
    """The folder, or a file casmem would write in it, is not casmem's (the CLI exits with 2)."""


# ------------------------------------------------------------------------------ default folder
def dir_name(name: str) -> str:
    """results/<dir_name(name)>: the name's ASCII letters and digits joined by '-', plus 8 hex of
    its sha256 when that drops anything but ASCII punctuation or spacing (other scripts, an empty
    name) or the name is long, so different names never share a default folder."""
    name = str(name)
    base = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    short = base[:64].rstrip("-")
    if name.isascii() and base and short == base:
        return base
    return (short or "run") + "-" + hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]


def output_path(cfg: dict, out, what: str = "out", memory: bool = True) -> tuple[Optional[Path], bool]:
    """(the folder, whether it is the name's default) for an `out` argument: None or False: no
    folder (in memory; with `memory` False, None means the default and False is refused); True:
    output.dir, else results/<dir_name(name)>; a non-empty str or path: that folder. '' and
    anything else (0, 5) is an OutputError (a ConfigError): an empty path is almost always an
    unset variable, and silently not writing would lose the results as surely."""
    from ..model.config import show
    if not memory and out is None:
        out = True
    if memory and (out is None or out is False):
        return None, False
    absent = ("None works in memory, True writes to output.dir or results/<name>" if memory
              else "None or True for output.dir or results/<name>")
    if out is True:
        d = cfg["output"]["dir"]
        if d is None:
            return Path("results") / dir_name(cfg["name"]), True
        if not str(d).strip():
            raise OutputError(f"output.dir {show(d)}: an empty path; give a folder, or null for "
                              f"results/{dir_name(cfg['name'])}")
        return Path(d), False
    if isinstance(out, (str, os.PathLike)) and not isinstance(out, bytes):
        if not str(os.fspath(out)).strip():
            raise OutputError(f"{what} {show(str(out))}: an empty path; give a folder ({absent})")
        return Path(out), False
    raise OutputError(f"{what}={show(out)}: expected a folder path (str or os.PathLike), or {absent}")


def config_fingerprint(cfg: dict) -> str:
    """sha256 of the resolved config without output.dir (where results go is not the run)."""
    from .provenance import json_default
    c = {k: (dict(v, dir=None) if k == "output" and isinstance(v, dict) else v) for k, v in cfg.items()}
    return hashlib.sha256(json.dumps(c, sort_keys=True, default=json_default).encode()).hexdigest()


# ------------------------------------------------------------------------------ the folder
def read_manifest(d: Path) -> Optional[dict]:
    """The folder's manifest, None if it has none (or not a readable one)."""
    m = _json(Path(d) / MANIFEST)
    if not isinstance(m, dict) or m.get("casmem_folder") != FORMAT or m.get("kind") not in KINDS \
            or not isinstance(m.get("files"), dict) or not isinstance(m.get("run_ids", []), list):
        return None
    m.setdefault("run_ids", [])
    return m


def _json(p: Path):
    try:
        if p.stat().st_size > 50_000_000:       # not a casmem file
            return None
        return json.loads(p.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None


DAMAGED = "damaged"


def record_run_id(p: Path) -> Optional[str]:
    """The run id a step record carries; DAMAGED for a zip (an npz) that cannot be read (cut
    short, as a copy or a disk error leaves it); None: not a casmem step record."""
    import numpy as np
    try:
        with np.load(p, allow_pickle=False) as z:
            if "record" not in z.files:
                return None
            rid = json.loads(str(z["record"])).get("run_id")
        return rid if isinstance(rid, str) else None
    except Exception:    # whatever numpy raises
        try:
            with open(p, "rb") as f:
                return DAMAGED if f.read(4) == b"PK\x03\x04" else None
        except OSError:
            return None


def legacy_manifest(d: Path) -> Optional[dict]:
    """The manifest of a folder written before manifests existed, from the marker its own files
    carry (None: no casmem marker)."""
    run, case, sweep, chk = (_json(d / n) for n in ("run.json", CASE_FILE, "sweep.json", "check.json"))
    files = {}
    if isinstance(chk, dict) and chk.get("casmem_check"):
        files.update({n: "check" for n in REPORTS if (d / n).exists()})
    run_ids = []
    if isinstance(run, dict) and run.get("casmem_run") and isinstance(run.get("run_id"), str):
        kind = "case" if isinstance(case, dict) and case.get("casmem_sweep_case") else "run"
        files.update({n: "run" for n in RUN_FILES if (d / n).exists()})
        files.update({n: "plot" for n in RUN_PLOTS if (d / n).exists()})
        # every record there was written by casmem (also those of a run that raced it)
        ids = {record_run_id(p) for p in (d / CHECKPOINTS).glob("step_*.npz")} - {None, DAMAGED, run["run_id"]}
        run_ids = sorted(ids) + [run["run_id"]]
    elif isinstance(case, dict) and case.get("casmem_sweep_case"):
        kind = "case"
    elif isinstance(sweep, dict) and sweep.get("casmem_sweep"):
        kind = "sweep"
        files.update({n: "sweep" for n in SWEEP_FILES + VESICLE_SWEEP_FILES if (d / n).exists()})
        files.update({n: "plot" for n in SWEEP_PLOTS + VESICLE_SWEEP_PLOTS if (d / n).exists()})
    else:
        return None
    if kind == "case" and (d / CASE_FILE).exists():
        files[CASE_FILE] = "case"
    return new_manifest(kind, files=files, run_ids=run_ids, adopted=True)


def new_manifest(kind: str, files=None, run_ids=None, adopted: bool = False) -> dict:
    m = {"casmem_folder": FORMAT,
         "about": ("casmem wrote the files listed under 'files' (and the step records of the runs in "
                   "'run_ids'); it deletes or overwrites only those. Other files here are never touched."),
         "kind": kind, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "files": dict(files or {}),
         "run_ids": list(run_ids or [])}
    if adopted:
        m["adopted"] = "written by a casmem without manifests; adopted from its own marker files"
    return m


class Folder:
    """A claimed output folder: `with Folder.claim(path, "run", {...}) as f: ...`.

    The claim holds the folder's lock until `close()` (or the process ends). `names` maps the
    files the writer is about to write (relative paths) to their role (run, plot, case, sweep,
    check); each must be absent or casmem's with that role, and is listed before it is written.
    """

    def __init__(self, path: Path, manifest: dict, lockfile, what: str):
        self.path = path
        self.manifest = manifest
        self._lock = lockfile
        self.what = what
        self._saved = json.dumps(manifest, sort_keys=True)
        self._made = False     # a new manifest: the first folder the claim made, or None (existed)

    # --- claiming ---------------------------------------------------------------------
    @classmethod
    def claim(cls, path, kind: Optional[str], names: Optional[dict] = None, *, later: Optional[dict] = None,
              force: bool = False, name: Optional[str] = None, same_name: bool = False,
              what: str = "--out") -> "Folder":
        """kind: run, case or sweep (the folder must be new, empty, casmem's of this kind, or
        `force`d), or None (a report: any folder; only `names` must be free). `names` are listed
        now; `later` (e.g. the plots, written at the end) are checked now and listed by the writer
        (`record`) just before it writes them. name: the config name, kept in the manifest;
        `same_name`: refuse a folder that holds the results of another name (a default folder,
        results/<name>, that two names would share)."""
        path = Path(path)
        names = dict(names or {})
        check = name if same_name else None
        every = dict(later or {}, **names)
        _busy(path, what)            # before writing anything: another writer (it may be filling the folder),
        _judge(path, _look(path, what), kind, every, force, check, what)    # or a folder that is not casmem's
        made = _first_missing(path)
        prepare_dir(path, what)
        lockfile = _lock(path, what)
        try:
            m = _look(path, what)
            _judge(path, m, kind, every, force, check, what)
            # what is on disk now ("" when nothing, or an adopted folder's marker files, is)
            saved = json.dumps(m, sort_keys=True) if m is not None and not m.get("adopted") else ""
            fresh = m is None
            if m is None:
                m = new_manifest(kind or "files")
            elif kind is not None and m["kind"] != kind:      # a folder of reports becomes a run's
                m["kind"] = kind
            if name is not None and kind is not None:
                m["name"] = name
            f = cls(path, m, lockfile, what)
            f._saved = saved
            f._made = made if fresh else False
            f.record({LOCK: "lock", MANIFEST: "manifest", **names})
            return f
        except WriteFailed as exc:
            _unlock(lockfile)
            raise OutputError(f"{what} {path}: cannot write there ({exc.strerror}); choose another "
                              f"directory ({what}) or free space") from None
        except BaseException:
            _unlock(lockfile)
            raise

    # --- the manifest -----------------------------------------------------------------
    @property
    def kind(self) -> str:
        return self.manifest["kind"]

    @property
    def files(self) -> dict:
        return self.manifest["files"]

    @property
    def run_ids(self) -> list:
        return self.manifest["run_ids"]

    @property
    def run_id(self) -> Optional[str]:
        return self.run_ids[-1] if self.run_ids else None

    def owns(self, rel: str, role: Optional[str] = None) -> bool:
        got = self.files.get(_rel(rel))
        return got is not None and (role is None or got == role)

    def record(self, names: dict) -> None:
        """List files (rel path -> role) before they are written; saves the manifest if it changed."""
        self.files.update({_rel(k): v for k, v in names.items()})
        self.save()

    def forget(self, *rels) -> None:
        for r in rels:
            self.files.pop(_rel(r), None)
        self.save()

    def set(self, **items) -> None:
        self.manifest.update(items)
        self.save()

    def save(self) -> None:
        text = json.dumps(self.manifest, sort_keys=True)
        if text == self._saved:
            return
        try:
            atomic_write(self.path / MANIFEST, json.dumps(self.manifest, indent=1, sort_keys=True).encode())
        except OSError as exc:
            raise WriteFailed(exc.errno, f"writing {self.path / MANIFEST} failed: {reason(exc)}") from exc
        self._saved = text

    # --- casmem's own files -----------------------------------------------------------
    def remove(self, *rels) -> None:
        """Delete files casmem wrote (listed ones; never another file) and forget them."""
        for r in rels:
            r = _rel(r)
            if r in self.files and r not in (LOCK, MANIFEST):
                p = self.path / r
                if not p.is_dir():
                    try:
                        p.unlink(missing_ok=True)
                    except OSError as exc:
                        raise WriteFailed(exc.errno, f"removing {p} failed: {reason(exc)}") from exc
                self.files.pop(r)
        self.save()

    def step_files(self) -> tuple[list, list]:
        """(the step records of this folder's runs, the other checkpoints/step_*.npz files)."""
        d = self.path / CHECKPOINTS
        ours, others = [], []
        if not self.owns(CHECKPOINTS) or not d.is_dir():
            return ours, others
        ids = set(self.run_ids) | {DAMAGED}      # a damaged record in casmem's checkpoints/ is casmem's
        for p in sorted(d.glob("step_*.npz")):
            (ours if STEP.fullmatch(p.name) and record_run_id(p) in ids else others).append(p)
        return ours, others

    def remove_temp_files(self, sub: str = "") -> list:
        """Temp files of casmem's own files that a killed atomic write left (in `sub`)."""
        d = self.path / sub if sub else self.path
        gone = []
        if d.is_dir():
            for p in d.glob(".*" + TMP_SUFFIX):
                if self._own_temp(sub, p.name):
                    p.unlink(missing_ok=True)
                    gone.append(p)
        return gone

    def _own_temp(self, sub: str, fname: str) -> bool:
        m = _TEMP.fullmatch(fname)
        if m is None:
            return False
        base = m.group(1)
        if base in (_PROBE, MANIFEST):
            return True
        if sub == CHECKPOINTS:
            return self.owns(CHECKPOINTS) and STEP.fullmatch(base) is not None
        return self.owns(f"{sub}/{base}" if sub else base)

    # --- the lock ---------------------------------------------------------------------
    def close(self) -> None:
        """Release the folder (idempotent). A claim that wrote nothing but the manifest and the
        lock (a refused or failed command) takes them away again, and the folders it made."""
        if self._lock is None:
            return
        try:
            if self._made is not False and not any(
                    (self.path / r).exists() for r in self.files if r not in (MANIFEST, LOCK)):
                (self.path / MANIFEST).unlink(missing_ok=True)
                (self.path / LOCK).unlink(missing_ok=True)      # while held: see _lock
                if self._made is not None:
                    d = self.path.absolute()
                    while True:
                        d.rmdir()                               # only if empty
                        if d == self._made or d.parent == d:
                            break
                        d = d.parent
        except OSError:
            pass
        _unlock(self._lock)
        self._lock = None

    @property
    def held(self) -> bool:
        return self._lock is not None

    @property
    def lock_note(self) -> str:
        """Why this folder is written without a lock ('' when it is locked)."""
        return NO_LOCK_NOTES.get(str(self.path), "")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def _first_missing(path: Path) -> Optional[Path]:
    """The outermost folder of `path` that does not exist yet (None: it exists)."""
    try:
        path = path.absolute()
        if path.exists():
            return None
        while not path.parent.exists() and path.parent != path:
            path = path.parent
        return path
    except OSError:
        return None


def _rel(r) -> str:
    return Path(r).as_posix()


def _look(path: Path, what: str) -> Optional[dict]:
    """The folder's manifest (or a legacy one) without writing anything; None if there is no
    folder or no casmem marker. A path that cannot be a folder is an OutputError."""
    try:
        if not path.exists():
            return None
        if not path.is_dir():
            raise OutputError(f"{what} {path}: it exists and is not a directory; choose another path")
        return read_manifest(path) or legacy_manifest(path)
    except OSError as exc:                  # a name too long, a part of the path a file, ...
        raise OutputError(f"{what} {path}: cannot write there ({reason(exc)}); choose another directory "
                          f"({what})") from None


def _entries(path: Path) -> list:
    try:
        return sorted(path.iterdir()) if path.is_dir() else []
    except OSError:
        return []


def _judge(path: Path, m: Optional[dict], kind, names: dict, force: bool, name, what: str) -> None:
    """Refuse (NotCasmems) a folder this writer may not use, or a file in `names` it may not write."""
    if not path.is_dir():
        return
    files = (m or {}).get("files", {})
    view = Folder(path, m or new_manifest("files"), None, what)
    way_out = f"choose another {what}" if what.startswith("--") else "choose another folder"
    if kind is not None:
        if m is not None and m["kind"] not in (kind, "files"):
            raise NotCasmems(f"{what} {path}: this is the folder of a casmem {m['kind']}, not of a {kind}; "
                             f"{way_out} (a {kind} needs a folder of its own)")
        if name is not None and m is not None and m.get("name") not in (None, name):
            raise NotCasmems(f"{what} {path}: the default folder of {name!r} holds the results of "
                             f"{m['name']!r}; {way_out}, or set output.dir")
        if not (m is not None and m["kind"] == kind) and not force:
            foreign = [p.name for p in _entries(path)
                       if not (p.name in files or p.name in (MANIFEST, LOCK) or view._own_temp("", p.name))]
            if foreign:
                raise NotCasmems(f"{what} {path}: the folder is not empty and is not casmem's ({_few(foreign)}; no "
                                 f"{MANIFEST}); {way_out}, or pass --force to write beside these files "
                                 "(casmem then still removes or overwrites only files it wrote)")
    theirs, other_role = [], []
    for rel, role in names.items():
        p = path / rel
        if (p.exists() or p.is_symlink()) and files.get(_rel(rel)) != role:
            (theirs if files.get(_rel(rel)) is None else other_role).append(str(p))
        if files.get(_rel(rel)) is None:   # what looks like its temp file was not left by casmem either
            theirs += [str(q) for q in p.parent.glob(f".{glob.escape(p.name)}.*{TMP_SUFFIX}")
                       if _TEMP.fullmatch(q.name)]
    if other_role:
        raise NotCasmems(f"{what} {path}: {_few(other_role)} {'is a file' if len(other_role) == 1 else 'are files'} "
                         f"of the {m['kind']} there (casmem wrote {'it' if len(other_role) == 1 else 'them'} for "
                         f"that, not for this); {way_out}")
    if theirs:
        one = len(theirs) == 1
        raise NotCasmems(f"{what} {path}: {_few(theirs)} already exist{'s' if one else ''} and casmem did not write "
                         f"{'it' if one else 'them'} (not in {MANIFEST}); move {'it' if one else 'them'} away or "
                         f"{way_out}")


def _few(items, n: int = 4) -> str:
    return ", ".join(items[:n]) + (f" and {len(items) - n} more" if len(items) > n else "")


def _busy(path: Path, what: str) -> None:
    """Busy if another writer holds the folder's lock (tested with a shared lock on the lock
    file, opened read-only: nothing is written)."""
    try:
        f = open(path / LOCK, "rb")
    except OSError:              # no folder or no lock file yet: nobody holds it
        return
    with f:
        if fcntl is None:
            return
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise Busy(_busy_words(path, what)) from None
            return
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _busy_words(path: Path, what: str) -> str:
    return (f"{what} {path}: busy: {holder_words(path / LOCK)} is writing it; wait until it ends, "
            f"or choose another {what if what.startswith('--') else 'folder'}")


def _holder() -> bytes:
    argv = list(sys.argv) or ["python"]
    first = Path(argv[0])
    argv[0] = f"python -m {first.parent.name}" if first.name == "__main__.py" else first.name
    cmd = " ".join(argv)
    return json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "command": cmd[:300],
                       "since": time.strftime("%Y-%m-%d %H:%M:%S")}).encode()


def _lock(path: Path, what: str):
    """The folder's lock, held (a file object), or Busy naming the holder."""
    p = path / LOCK
    for _ in range(5):
        try:
            f = open(p, "a+b")       # never truncates: a holder's line stays readable
        except PermissionError:      # another user's lock file in a shared folder: lock it read-only
            try:
                f = open(p, "rb")
            except OSError as exc:
                raise OutputError(f"{what} {path}: cannot write there ({reason(exc)}); choose another "
                                  f"directory ({what}) or fix its permissions") from None
        except OSError as exc:
            raise OutputError(f"{what} {path}: cannot write there ({reason(exc)}); choose another "
                              f"directory ({what}) or fix its permissions") from None
        if fcntl is None:
            NO_LOCK_NOTES[str(path)] = f"{path}: this platform has no flock, so a second writer would not be refused"
            break
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in NO_LOCKS:    # e.g. NFS mounted with nolock: write, but say it is unguarded
                NO_LOCK_NOTES[str(path)] = (f"{path}: the file system offers no locks ({reason(exc)}), so "
                                            "a second writer into this folder would not be refused")
                break
            f.close()
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise Busy(_busy_words(path, what)) from None
            raise OutputError(f"{what} {path}: cannot lock it ({reason(exc)})") from None
        try:
            same = os.fstat(f.fileno()).st_ino == os.stat(p).st_ino
        except OSError:
            same = False
        if not same:             # replaced between open and lock: lock the file now there
            f.close()
            continue
        NO_LOCK_NOTES.pop(str(path), None)
        break
    else:
        raise Busy(f"{what} {path}: busy: its lock file keeps changing; choose another {what}")
    try:
        f.seek(0)
        f.truncate()
        f.write(_holder())
        f.flush()
    except (OSError, ValueError):    # opened read-only: locked, but the holder is not named
        pass
    return f


NO_LOCKS = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.ENOSYS, errno.EINVAL}
NO_LOCK_NOTES: dict = {}      # folder -> why it is written without a lock (Folder.lock_note)


def _unlock(f) -> None:
    try:
        f.seek(0)
        f.truncate()             # no stale holder line
    except (OSError, ValueError):
        pass
    try:
        if fcntl is not None:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    except (OSError, ValueError):
        pass
    f.close()


def holder_words(lock_path: Path) -> str:
    """Who holds a folder, from its lock file: 'casmem process 123 (casmem run c.yaml ..., since ...)'."""
    for _ in range(50):          # a holder writes its line just after it takes the lock
        info = _json(lock_path)
        if isinstance(info, dict) and "pid" in info:
            break
        time.sleep(0.01)
    else:
        return "another casmem process"
    pid, host = info.get("pid"), info.get("host")
    here = host == socket.gethostname()
    if here and pid == os.getpid():
        words = f"another writer in this process ({pid}"
    else:
        words = f"casmem process {pid}" + ("" if here else f" on {host}") + " ("
        if here and isinstance(pid, int) and not _alive(pid):
            words += "ended; a process it started still holds the folder; "
    return words + f"{info.get('command', '?')}, since {info.get('since', '?')})"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True
