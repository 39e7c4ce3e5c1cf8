"""Compiled CasADi functions: generated C built by the system C compiler, cached on disk, with
CasADi's SX virtual machine as the fallback; and zero-copy evaluation through Function.buffer().

`compile_function(fun)` returns `fun` compiled (generated C, `cc -O2 -fPIC -shared`) or, when
no compiler is found or anything about compiling or caching fails, `fun` itself: the SX virtual
machine gives the same numbers, about three times slower on the Newton path's stage blocks.
Compiling is never a reason to fail.

Cache: `$XDG_CACHE_HOME/casmem/codegen` (default ~/.cache/casmem/codegen), one shared object
per function, named by a hash of the serialized function, the CasADi version and the compiler
command, written by atomic rename (parallel sweep workers may compile the same function at
once). An unwritable cache directory compiles into a per-process temporary directory instead;
a cached object is loaded only if it matches the digest written after it, else rebuilt. `CASMEM_CODEGEN=0` (or `compiler()` returning None) selects
the virtual machine.

Generated code is compiled with -ffp-contract=off (no fused multiply-adds), so compiled and
virtual-machine evaluations agree to the last bit (tests/test_newton.py checks it), and a run
resumed on a machine without a compiler continues bit for bit.
"""
from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Optional

import casadi as ca
import numpy as np

FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")
_LOADED: dict = {}          # cache key -> the loaded external Function (one dlopen per process)
_TMP: Optional[str] = None  # per-process fallback directory
STATS = {"compiled": 0, "cached": 0, "vm": 0, "compile_seconds": 0.0}


def compiler() -> Optional[str]:
    """The C compiler: $CC, else gcc, else cc (None: none found, or CASMEM_CODEGEN=0)."""
    if os.environ.get("CASMEM_CODEGEN", "1") == "0":
        return None
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name:
            path = shutil.which(name)
            if path:
                return path
    return None


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "casmem" / "codegen"


def _tmp_dir() -> str:
    global _TMP
    if _TMP is None:
        _TMP = tempfile.mkdtemp(prefix="casmem_codegen_")
        atexit.register(shutil.rmtree, _TMP, True)
    return _TMP


def _key(fun: ca.Function, cc: str) -> str:
    h = hashlib.sha256()
    for part in (fun.serialize(), ca.__version__, os.path.basename(cc), " ".join(FLAGS)):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:20]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _intact(so: Path) -> bool:
    """The cached object and the digest written after it agree (loading a damaged object can
    crash the process, so it is never tried)."""
    try:
        return so.with_suffix(".sha256").read_text().strip() == _digest(so)
    except OSError:
        return False


def _build(fun: ca.Function, cc: str, so: Path) -> None:
    """Generate C for `fun`, compile it to `so` and write its digest (each by atomic rename)."""
    import time
    t0 = time.perf_counter()
    work = tempfile.mkdtemp(prefix="casmem_cg_", dir=so.parent)
    try:
        cg = ca.CodeGenerator("f.c", {"with_header": False})
        cg.add(fun)
        cg.generate(work + os.sep)
        tmp = os.path.join(work, "f.so")
        subprocess.run([cc, *FLAGS, "-o", tmp, os.path.join(work, "f.c"), "-lm"], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, timeout=600)
        digest = os.path.join(work, "f.sha256")
        Path(digest).write_text(_digest(Path(tmp)))
        os.replace(tmp, so)
        os.replace(digest, so.with_suffix(".sha256"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    STATS["compiled"] += 1
    STATS["compile_seconds"] += time.perf_counter() - t0


def _load(name: str, so: Path) -> ca.Function:
    return ca.external(name, str(so))


def compile_function(fun: ca.Function) -> ca.Function:
    """`fun` compiled through the disk cache, or `fun` itself (the SX virtual machine)."""
    cc = compiler()
    if cc is None:
        STATS["vm"] += 1
        return fun
    try:
        key = _key(fun, cc)
    except Exception:        # a function that cannot be serialized: evaluate it as it is
        STATS["vm"] += 1
        return fun
    if key in _LOADED:
        return _LOADED[key]
    name = fun.name()
    for directory in (cache_dir(), None):
        try:
            d = Path(directory) if directory is not None else Path(_tmp_dir())
            d.mkdir(parents=True, exist_ok=True)
            so = d / f"{name}_{key}.so"
            if so.exists() and _intact(so):
                try:
                    out = _load(name, so)
                    STATS["cached"] += 1
                    _LOADED[key] = out
                    return out
                except Exception:           # not loadable here (another ABI): rebuild it
                    pass
            _build(fun, cc, so)
            out = _load(name, so)
            _LOADED[key] = out
            return out
        except Exception:       # unwritable cache, compiler error, ...: try the next place
            continue
    STATS["vm"] += 1
    return fun


class Buffered:
    """A CasADi Function evaluated through Function.buffer(): numpy in, numpy out, no copies.

    `args[i]` and `res[i]` are preallocated numpy arrays (the nonzeros of input / output i);
    fill the args, call, read the results (overwritten by the next call)."""

    def __init__(self, fun: ca.Function):
        self.fun = fun
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        self.res = [np.zeros(fun.nnz_out(i)) for i in range(fun.n_out())]
        self._buf, self._eval = fun.buffer()
        for i, a in enumerate(self.args):
            self._buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self._buf.set_res(i, memoryview(r))

    def __call__(self):
        self._eval()
        return self.res


def mapped(fun: ca.Function, n: int) -> Buffered:
    """`fun` compiled (or not) and mapped serially over n stages, evaluated through buffers."""
    return Buffered(compile_function(fun).map(n, "serial"))
