"""Files that are never half written: write to a temp file in the same folder, then rename."""
from __future__ import annotations

import os
import secrets
from pathlib import Path

from ..model.config import ConfigError

TMP_SUFFIX = ".tmp"          # atomic_write's temp files: ".<name>.<random>.tmp"


def atomic_write(path: Path, data: bytes, durable: bool = False) -> None:
    """Write to a temp file in the same folder, then rename: never half a file.

    The rename is atomic against a killed process; `durable` also fsyncs (power loss). The
    temp file is created with mode 0666 filtered by the process umask, like any new file.
    """
    path = Path(path)
    tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}{TMP_SUFFIX}"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def remove_temp_files(d: Path) -> list:
    """Temp files a killed process left behind (never renamed into place, so never read)."""
    gone = []
    if d.is_dir():
        for p in d.glob(".*" + TMP_SUFFIX):
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone


class OutputError(ConfigError):
    """An output path that cannot be used (the CLI exits with 2 before any solve)."""


class WriteFailed(OSError):
    """Writing a result failed during a run (a full disk, a lost mount): what was written
    before stays whole (every file is replaced atomically)."""


def reason(exc: OSError) -> str:
    """What an OSError means for the user, in words."""
    import errno
    words = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
             errno.EACCES: "permission denied", errno.EPERM: "permission denied",
             errno.EROFS: "the file system is read-only", errno.ENOTDIR: "a part of the path is a file",
             errno.EEXIST: "it exists and is not a directory", errno.ENAMETOOLONG: "the name is too long"}
    return words.get(exc.errno, exc.strerror or str(exc))


def prepare_dir(path, what: str = "--out") -> Path:
    """Create the output directory (and its parents) and make sure it can be written, before
    any solve; OutputError names the path and what to do."""
    path = Path(path)
    try:
        if path.exists() and not path.is_dir():
            raise OutputError(f"{what} {path}: it exists and is not a directory; choose another path")
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".casmem-write-test.{secrets.token_hex(4)}{TMP_SUFFIX}"
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        try:
            os.write(fd, b"0")
        finally:
            os.close(fd)
            probe.unlink(missing_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {path}: cannot write there ({reason(exc)}); choose another directory "
                          f"(--out) or fix its permissions") from None
    return path
